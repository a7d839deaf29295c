"""hexapod experiment envelope: geometry, slip and action bookkeeping, JSON shape, one real cell."""
import json
import math
import os

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hexapod.firmware_py.config import load_robot_config  # noqa: E402
from hexapod.sim_hal import make_terrain  # noqa: E402
from hexapod.tools import cli, envelope as ev, envelope_plot  # noqa: E402


def test_every_path_fits_the_roof_centred_and_headed_along_its_direction():
    ter = make_terrain("pitch-6/12")
    ang = ter.segments[0].angle
    ex_, eu, en = ev.roof_axes(ang)
    assert abs(ex_ @ eu) < 1e-12 and abs(eu @ en) < 1e-12 and en[2] > 0
    for name, d in ev.DIRECTIONS.items():
        x, y, yaw = ev.start_pose(ter, name, 1.0, "heading")
        dx, du = (0.0, 0.0) if d is None else d
        # the path's middle is the roof centre (x 0, 1.5 m up the slope)
        assert x + 0.5 * dx == pytest.approx(0.0)
        assert y / math.cos(ang) + 0.5 * du == pytest.approx(ev.CENTRE_U)
        if d is not None:        # heading yaw 0 faces up the slope; (-sin, cos) = direction
            assert (-math.sin(yaw), math.cos(yaw)) == pytest.approx(d)
        assert ev.start_pose(ter, name, 1.0, "body")[2] == 0.0
    with pytest.raises(ValueError, match="does not fit"):
        ev.start_pose(ter, "across-left", 1.5, "heading")
    assert ev.command_for("across-left", "heading", 0.1, 0.3) == (0.0, 0.1, 0.0)
    assert ev.command_for("across-left", "body", 0.1, 0.3) == (-0.1, 0.0, 0.0)
    assert ev.command_for("turn", "heading", 0.1, 0.3) == (0.0, 0.0, 0.3)
    assert ev.command_for("stand", "body", 0.1, 0.3) == (0.0, 0.0, 0.0)
    scene = ev.make_scene(3, "down", 1.0, "heading", 0.8)
    assert scene.name == "pitch-3/12" and abs(scene.start[2]) == pytest.approx(math.pi)
    assert scene.friction == 0.8


class _FakeTruth:
    """Six feet: tibia frames and contact points set by the test."""

    def __init__(self):
        self.x = np.zeros((6, 3)) + [0.0, 0.0, 0.05]
        self.rot = np.tile(np.eye(3), (6, 1, 1))
        self.cp = np.zeros((6, 3))

    def foot_frames(self):
        return self.x.copy(), self.rot.copy()

    def foot_contact_points(self):
        return self.cp.copy()


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_slip_counts_sliding_in_stance_not_rolling_nor_swing():
    t = _FakeTruth()
    slip = ev._Slip(np.array([0.0, 0.0, 1.0]))
    stance = np.ones(6, bool)
    stance[5] = False                                   # foot 5 swings all along
    slip.update(t, stance)
    for _ in range(10):
        t.x[0] += [0.001, 0.0, 0.0]                     # foot 0 slides 1 mm per tick
        t.cp[0] += [0.001, 0.0, 0.0]
        t.x[0, 2] += 0.0                                # (normal motion is not slip)
        t.x[1, 2] += 0.0005                             # foot 1: pressed in, normal only
        t.cp[1, 2] += 0.0005
        r = _rot_y(0.02)                                # foot 2 rolls about its contact point
        t.x[2] = t.cp[2] + r @ (t.x[2] - t.cp[2])
        t.rot[2] = r @ t.rot[2]
        t.x[5] += [0.01, 0.0, 0.0]                      # swinging foot moves a lot
        t.cp[5] += [0.01, 0.0, 0.0]
        slip.update(t, stance)
    t.x[0] -= [0.004, 0.0, 0.0]                         # one tick back: net 6 mm, path 14 mm
    t.cp[0] -= [0.004, 0.0, 0.0]
    slip.update(t, stance)
    slip.close()
    assert slip.net[0] == pytest.approx(0.006) and slip.path[0] == pytest.approx(0.014)
    assert slip.touchdown[0] == pytest.approx(0.003)    # the first TOUCHDOWN_TICKS ticks
    assert slip.path[1] == pytest.approx(0.0, abs=1e-12)
    assert slip.path[2] == pytest.approx(0.0, abs=1e-9)
    assert slip.path[5] == 0.0 and slip.net[3] == 0.0


def test_actions_measure_downhill_motion_from_where_each_action_started():
    a = ev._Actions()
    a.update(0.0, "none", (), 1.50)
    a.update(0.1, "none", (), 1.40)                     # walking down: no action, not counted
    a.update(0.2, "crouch", ("tilt_high",), 1.40)
    a.update(0.3, "crouch", ("tilt_high",), 1.39)
    a.update(0.4, "sit", ("tilt",), 1.385)              # escalation: still from 1.40
    a.update(0.5, "none", (), 1.30)                     # cleared: not counted
    a.update(0.6, "hold", ("margin",), 1.30)
    a.update(0.7, "hold", ("margin",), 1.302)           # uphill: no increase
    assert a.worst == pytest.approx(0.015)
    assert [e["action"] for e in a.events] == ["crouch", "sit", "hold"]
    assert a.events[0] == {"t": 0.2, "action": "crouch", "faults": ["tilt_high"]}


def _fake_run(cfg, case, seed, **kw):
    ok = not (case.pitch >= 8 and case.direction == "turn")
    return {"pitch": case.pitch, "direction": case.direction, "gait": case.gait,
            "arm": case.arm, "seed": seed, "outcome": "ok" if ok else "fell", "success": ok,
            "fell": not ok, "faults": [] if ok else ["tilt"],
            "distance_made_good_m": None if case.direction in ("turn", "stand") else 1.0,
            "turned_deg": 360.0 if case.direction == "turn" else 0.0,
            "slip_max_per_m": None if case.direction in ("turn", "stand") else 2.0 + seed,
            "slip_max_mm": 3.0, "creep_downhill_mm": 1.0 * seed, "creep_mm": 1.0,
            "margin_min_mm": 50.0 - seed, "ridge_increase_mm": 0.0, "wall_s": 0.5,
            "walk_time_s": 10.0 if ok else None}


def test_grid_json_tables_and_picture_with_a_fake_runner(tmp_path):
    cfg = load_robot_config()
    out = str(tmp_path / "env.json")
    lines = []
    res = ev.envelope(cfg, pitches=[0, 8], directions=["up", "turn", "stand"],
                      gaits=["tripod", "wave"], trials=2, seed=3, out=out, runner=_fake_run,
                      progress=lines.append)
    assert len(res["runs"]) == 2 * 3 * 2 * 2 and len(lines) == len(res["runs"])
    assert "24/24" in lines[-1] and "eta" in lines[-1]
    cells = {(r["gait"], r["direction"], r["pitch"]): r for r in res["results"]}
    up = cells[("tripod", "up", 0.0)]
    assert up["success_rate"] == 1.0 and up["slip_max_per_m"] == 6.0     # seeds 3, 4
    assert up["slip_max_per_m_mean"] == 5.5 and up["margin_worst_mm"] == 46.0
    bad = cells[("wave", "turn", 8.0)]
    assert bad["success_rate"] == 0.0 and bad["falls"] == 2 and bad["faults"] == {"tilt": 2}
    assert bad["stood"] == 0 and bad["margin_worst_mm"] is None     # never on its feet
    assert ev.reaggregate(json.loads(json.dumps(res)))["results"] == res["results"]
    with open(out) as f:
        assert json.load(f) == json.loads(json.dumps(res)) and res["complete"] is True
    assert [p for p in os.listdir(str(tmp_path)) if p.endswith(".tmp")] == []
    table = envelope_plot.format_table(res)
    assert "| turn | 2/2 | 0/2 fell 2 |" in table and "gait wave, arm ours" in table
    png = envelope_plot.plot(res, str(tmp_path / "env.png"))
    with open(png, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="unknown direction"):
        ev.envelope(cfg, directions=["sideways"], runner=_fake_run)
    with pytest.raises(ValueError, match="unknown gait"):
        ev.envelope(cfg, gaits=["gallop"], runner=_fake_run)


def test_a_run_that_slides_down_the_roof_is_no_success():
    """Issue 11: a walk or turn that makes its distance but ends more than SLIDE_LIMIT
    further down the roof than asked is ``slid`` (a full turn on 6/12 slid 0.5 m and
    counted as a success); the worse outcomes still win."""
    assert ev.outcome(False, False, False, True, None) == "ok"           # level roof
    assert ev.outcome(False, False, False, True, ev.SLIDE_LIMIT) == "ok"
    assert ev.outcome(False, False, False, True, ev.SLIDE_LIMIT + 0.1) == "slid"
    assert ev.outcome(False, False, False, True, -500.0) == "ok"         # went uphill
    assert ev.outcome(False, False, False, False, 500.0) == "short"
    assert ev.outcome(False, False, True, True, 500.0) == "fault"
    assert ev.outcome(False, True, True, True, 500.0) == "faulted"
    assert ev.outcome(True, True, True, True, 500.0) == "fell"
    cell = ev.aggregate([{"success": False, "outcome": "slid", "faults": [], "fell": False},
                         {"success": True, "outcome": "ok", "faults": [], "fell": False}])
    assert cell["successes"] == 1 and cell["outcomes"]["slid"] == 1
    assert envelope_plot.cause(dict(cell, direction="turn")) == "slid 1"


def test_bad_arguments_are_one_clear_message(capsys):
    assert cli.main(["experiment", "envelope", "--directions", "up,sideways"]) == 2
    assert "unknown direction(s) sideways" in capsys.readouterr().err
    assert cli.main(["experiment", "envelope", "--distance", "1.5"]) == 2
    assert "does not fit" in capsys.readouterr().err


def test_one_real_short_cell_across_a_roof_and_a_short_stand(capsys, tmp_path):
    out = str(tmp_path / "env.json")
    # (1/12: across a steeper roof the walk is refused, supervisor.rated_across_pitch_deg)
    assert cli.main(["experiment", "envelope", "--trials", "1", "--pitches", "1",
                     "--directions", "across-right,stand", "--distance", "0.25",
                     "--stand-time", "6", "--json", "--quiet", "--out", out]) == 0
    res = json.loads(capsys.readouterr().out)
    walk, stand = res["runs"]
    assert walk["terrain"] == "pitch-1/12" and walk["outcome"] == "ok" and walk["success"]
    assert 0.25 <= walk["distance_made_good_m"] < 0.4 and walk["faults"] == []
    assert len(walk["slip_mm"]) == 6 and all(v >= 0 for v in walk["slip_mm"])
    assert all(p >= n - 1e-6 for p, n in zip(walk["slip_path_mm"], walk["slip_mm"]))
    assert walk["slip_max_per_m"] == pytest.approx(walk["slip_max_mm"]
                                                   / walk["distance_made_good_m"], rel=0.01)
    assert walk["margin_min_mm"] > 0 and walk["ridge_increase_mm"] == 0.0
    assert stand["success"] and stand["distance_made_good_m"] is None
    assert stand["walk_time_s"] >= 6.0 and stand["creep_downhill_settled_mm"] < 10
    assert abs(stand["feet_downhill_mm"]) < 10 and stand["slip_max_mm"] < 20
    assert [r["successes"] for r in res["results"]] == [1, 1]
    with open(out) as f:
        assert json.load(f) == res
