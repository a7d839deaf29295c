"""hexapod experiment sweep: classes, the flat reference, aggregates, plots, --feet."""
import io
import json
import types

import pytest

pytest.importorskip("mujoco")

from hexapod.firmware_py.config import load_robot_config  # noqa: E402
from hexapod.tools import cli, experiments as ex, sweep as sw  # noqa: E402


def _fake_run(terrain, seed, controller, cross=None, outcome="ok", faults=(), on_roof=6,
              over_roof=6, off_ticks=0):
    reached = cross is not None
    return {"outcome": outcome, "reached_goal": reached, "crossing_time_s": cross,
            "distance_made_good_m": 0.8 if reached else 0.1, "faults": list(faults),
            "margin_mm": {"min": 50.0 + seed, "mean": 90.0, "max": 120.0},
            "feet_end": {"over_roof": over_roof, "on_roof": on_roof, "clearance_mm": [0.0] * 6},
            "foot_off_roof_ticks": off_ticks, "wall_s": 0.1}


def test_classes_from_ground_truth():
    def c(**kw):
        return sw.classify(_fake_run(None, 0, "fuzzy", **kw))
    assert c(cross=9.0) == "success"
    assert c(outcome="fell") == "fell"
    assert c(outcome="faulted", faults=["foothold"]) == "clean_stop"
    assert c(outcome="faulted", on_roof=5) == "stop_foot_up"
    assert c(outcome="faulted", over_roof=5, on_roof=5) == "foot_off_roof"
    assert c(outcome="stuck", off_ticks=3) == "foot_off_roof"
    assert c(outcome="stuck") == "stuck"
    assert c(outcome="ok") == "stuck"                 # still walking at the timeout, short


def test_cases_grid_names_and_path_lengths():
    cases = sw.make_cases(ridges=[30], valleys=[], steps=[-10], roofs=["level", "4/12"])
    names = [c["name"] for c in cases]
    assert names == ["ridge30-level-straight", "ridge30-level-oblique", "ridge30-4/12-straight",
                     "ridge30-4/12-oblique", "step-10-level-straight", "step-10-level-oblique",
                     "step-10-4/12-straight", "step-10-4/12-oblique"]
    by = {c["name"]: c for c in cases}
    assert by["step-10-level-straight"]["path_m"] == pytest.approx(0.8)
    assert by["step-10-level-oblique"]["path_m"] == pytest.approx(0.8 * 2 ** 0.5, abs=1e-3)
    assert by["ridge30-level-straight"]["path_m"] == pytest.approx(0.8 / 0.9659, abs=1e-3)
    assert by["ridge30-level-oblique"]["terrain"].x_range == (-1.5, 1.5)
    assert by["ridge30-level-straight"]["terrain"].x_range == (-1.0, 1.0)
    with pytest.raises(ValueError, match="crossing"):
        sw.make_cases(crossings=["sideways"])
    with pytest.raises(ValueError, match="no cases"):
        sw.make_cases(ridges=[], valleys=[], steps=[])


def test_sweep_with_a_fake_runner_references_ratios_and_json(tmp_path):
    cfg = load_robot_config()
    seen = []

    def fake(cfg, terrain, seed=0, controller=None, series_dt=None, feet_truth=False, **kw):
        seen.append((terrain.name, controller, series_dt, feet_truth))
        if terrain.name == "flat":                # t(d) = 2 s + d / 0.1 m/s
            return _fake_run(terrain, seed, controller, cross=2.0 + terrain.goal_y / 0.1)
        if controller == "fuzzy":
            r = _fake_run(terrain, seed, controller, cross=12.0)
            if series_dt:
                r["series"] = {"t_s": [0.0, 0.05], "margin_mm": [80.0, None],
                               "pitch_deg": [1.0, 2.0], "roll_deg": [0.0, 0.1],
                               "height_mm": [120.0, 121.0], "y_m": [0.45, 0.46]}
            return r
        return _fake_run(terrain, seed, controller, outcome="faulted", faults=["foothold"])

    cases = sw.make_cases(ridges=[30], valleys=[], steps=[], roofs=["level"],
                          crossings=["straight"])
    out = str(tmp_path / "s.json")
    bar = io.StringIO()
    res = sw.sweep(cfg, cases, trials=2, runner=fake, out=out, progress=sw.ProgressBar(bar))
    assert len(seen) == 2 * 2 * 2 + 2 * 2 and all(ft for *_, ft in seen)
    # the representative's series: trial 0 of each arm only
    assert sum(1 for _, _, s, _ in seen if s) == 2
    assert res["reference"]["ours"]["fit"] == {"t0_s": 2.0, "speed_mps": 0.1}
    ours, base = res["results"]
    ref = 2.0 + cases[0]["path_m"] / 0.1
    assert ours["successes"] == 2 and ours["crossing_ratio"] == pytest.approx(12.0 / ref, abs=1e-3)
    assert ours["reference_time_s"] == pytest.approx(ref, abs=1e-3)
    assert base["classes"]["clean_stop"] == 2 and base["fault_names"] == {"foothold": 2}
    assert base["crossing_ratio"] is None and base["margin_worst_mm"] == 50.0
    s = res["summary"]
    assert s["ours"]["success_rate"] == 1.0 and s["ours"]["runs"] == 2
    assert s["baseline"]["classes"]["clean_stop"] == 2 and s["baseline"]["falls"] == 0
    with open(out) as f:
        assert json.load(f) == res
    assert "12/12 runs" in bar.getvalue()
    assert "ridge30-level-straight" in sw.format_table(res)
    # plots from the result
    from hexapod.tools.sweep_plot import plot
    paths = plot(res, str(tmp_path / "png"))
    assert [p.rsplit("/", 1)[1] for p in paths] == ["sweep_success.png", "sweep_crossing.png",
                                                     "sweep_run.png"]
    for p in paths:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_one_real_tiny_sweep_and_the_cli(tmp_path, capsys):
    out = str(tmp_path / "sweep.json")
    rc = cli.main(["experiment", "sweep", "--ridges", "none", "--valleys", "none",
                   "--steps", "10", "--roofs", "level", "--crossings", "straight",
                   "--arms", "ours", "--trials", "1", "--quiet", "--out", out])
    assert rc == 0
    with open(out) as f:
        res = json.load(f)
    assert res["complete"] and [c["name"] for c in res["cases"]] == ["step+10-level-straight"]
    run = [r for r in res["runs"] if r["case"] == "step+10-level-straight"][0]
    assert run["class"] == "success" and run["feet_end"]["on_roof"] == 6
    assert run["series"]["t_s"][0] == 0.0 and len(run["series"]["margin_mm"]) > 100
    fit = res["reference"]["ours"]["fit"]
    assert 0.07 < fit["speed_mps"] < 0.12           # the gait's speed on flat ground
    r = res["results"][0]
    assert 0.9 < r["crossing_ratio"] < 1.3
    capsys.readouterr()
    assert cli.main(["experiment", "sweep", "--from", out, "--plots", str(tmp_path)]) == 0
    assert "plot:" in capsys.readouterr().out


def test_feet_are_wired_through_the_experiments_into_the_sim():
    """--feet fsr|switch reaches SimHal (its contacts) and the config, clean is the sim's."""
    from hexapod.tools.sim_runs import run_walk
    cfg = load_robot_config()
    seen = []

    def runner(cfg, terrain, **kw):
        def probe(sim):
            seen.append((type(sim.contacts).__name__, cfg.foot_sensors.kind))
        return run_walk(cfg, terrain, footholds=probe, **dict(kw, duration=0.3))

    for feet in ("clean", "fsr", "switch"):
        res = ex.slopes(cfg, trials=1, pitches=[2], distance=0.1, arms=["ours"], runner=runner,
                        feet=feet)
        assert res["feet"] == feet
    assert seen == [("SimFootContacts", "none"), ("SimFsrContacts", "fsr"),
                    ("SimSwitchContacts", "switch")]
    with pytest.raises(ValueError, match="feet"):
        ex.transitions(cfg, trials=1, terrains=["ridge"], runner=runner, feet="piezo")


def test_transitions_and_sweep_pass_feet_and_footholds_to_the_runner():
    cfg = load_robot_config()
    got = []

    def fake(cfg, terrain, footholds=None, sim_overrides=None, **kw):
        got.append((cfg.touchdown.enabled, cfg.foot_sensors.kind, sim_overrides,
                    footholds is None))
        return _fake_run(terrain, 0, "fuzzy", cross=9.0)

    ex.transitions(cfg, trials=1, terrains=["flashing"], arms=["ours"], runner=fake,
                   footholds="contact", feet="switch")
    cases = sw.make_cases(ridges=[], valleys=[], steps=[5], roofs=["level"],
                          crossings=["straight"])
    sw.sweep(cfg, cases, trials=1, arms=["ours"], runner=fake, footholds="oracle", feet="fsr")
    assert got[0] == (True, "switch", {"feet": "switch"}, True)
    assert got[1:] == [(False, "fsr", {"feet": "fsr"}, False)] * 3


def test_a_foothold_source_is_one_registry_entry(monkeypatch):
    """A new --footholds choice: a factory f(sim, cfg) and the config arm it needs."""
    cfg = load_robot_config()
    built = []

    class Source:
        max_abs_dz = 0.0

    choice = ex.FootholdChoice("test source", note="footholds=test",
                               source=lambda sim, c: built.append(c.touchdown.enabled) or Source(),
                               configure=lambda c: c.with_touchdown(enabled=True),
                               report=lambda src: {"made": src is not None})
    monkeypatch.setitem(ex.FOOTHOLD_SOURCES, "test", choice)

    def fake(cfg, terrain, footholds=None, **kw):
        footholds(types.SimpleNamespace())
        return _fake_run(terrain, 0, "fuzzy", cross=9.0)

    res = ex.transitions(cfg, trials=1, terrains=["ridge"], arms=["ours"], runner=fake,
                         footholds="test")
    assert built == [True] and "footholds=test" in res["notes"]
    with pytest.raises(ValueError, match="footholds"):
        ex.transitions(cfg, trials=1, terrains=["ridge"], runner=fake, footholds="magic")
