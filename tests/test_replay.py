"""Replay: recorded inputs through the pure step reproduce the recorded targets exactly."""
import json

import numpy as np
import pytest

from hexapod.firmware_py.service import loop as floop
from hexapod.firmware_py.commands import Command
from hexapod.hal.fake import FakeBattery, FakeClock, FakeContacts, FakeImu, FakeServoBus
from hexapod.hal import Hal
from hexapod.tools import cli
from hexapod.firmware_py.service.logformat import read_log, replay_record
from hexapod.firmware_py.service.telemetry import TelemetryWriter
from hexapod.tools.replay import replay


def _record_run(robot, path, seconds=4.0, contacts=None):
    """Arm, stand, walk on the in-memory HAL with a noisy IMU; log like hexapod run does."""
    rng = np.random.default_rng(5)
    clock = FakeClock()

    def script(t):
        return (np.array([0.0, 0.3, 9.8]) + rng.normal(0, 0.05, 3), rng.normal(0, 0.002, 3))
    hal = Hal(clock=clock, servos=FakeServoBus(limits=robot.limits_per_joint),
              imu=FakeImu(clock, script), battery=FakeBattery(7.9),
              contacts=None if contacts is None else FakeContacts(clock, contacts))
    writer = TelemetryWriter(path, header={"config": robot.source, "controller": "fuzzy",
                                           "swing": "bezier"})
    hc = floop.HalController(hal, robot, lambda t: Command(vy=0.08), auto_arm=True,
                             on_tick=lambda rec, s: writer.put(replay_record(rec, hc)))
    floop.RateLoop(clock, robot.dt).run(lambda now, dt: (hc.tick(now, dt), True)[1],
                                        max_ticks=int(seconds / robot.dt))
    writer.close()
    return hc


def test_replay_reproduces_the_recording_bit_for_bit(robot, tmp_path):
    path = str(tmp_path / "run.jsonl")
    hc = _record_run(robot, path)
    assert hc.state.mode == "walking"
    _, recs = read_log(path)
    rep = replay(robot, recs)
    assert rep["identical"] and rep["ticks"] == len(recs) and rep["max_target_diff_deg"] == 0


def test_replay_with_foot_contacts_is_bit_exact(robot, tmp_path):
    """Touch-down detection on: the contacts are logged and replayed (a foot that finds
    the ground only some ticks makes the gait pause and the offsets move)."""
    cfg = robot.with_touchdown(enabled=True)
    rng = np.random.default_rng(3)
    path = str(tmp_path / "run.jsonl")
    hc = _record_run(cfg, path, contacts=lambda t: rng.random(6) < 0.7)
    _, recs = read_log(path)
    assert any(r["input"]["contacts"] is not None for r in recs)
    assert any(np.abs(r["foot_dz"]).max() > 0.001 for r in recs if r["foot_dz"] is not None)
    rep = replay(cfg, recs)
    assert rep["identical"] and rep["max_target_diff_deg"] == 0
    assert not replay(robot, recs)["identical"]        # without touch-down it differs
    assert hc.state.mode == "walking"


def test_replay_detects_a_changed_controller_and_a_changed_log(robot, tmp_path):
    path = str(tmp_path / "run.jsonl")
    _record_run(robot, path)
    _, recs = read_log(path)
    other = replay(robot, recs, controller="off")
    assert not other["identical"] and other["max_compensation_diff_deg"] > 0.1
    recs[300]["targets"][2][1] += 0.01                       # tamper with one joint target
    rep = replay(robot, recs)
    assert not rep["identical"] and rep["first_differing_tick"] == 300
    assert rep["max_target_diff_deg"] == pytest.approx(np.degrees(0.01), rel=1e-6)


def test_replay_cli_and_a_log_without_inputs(robot, tmp_path, capsys):
    path = str(tmp_path / "run.jsonl")
    _record_run(robot, path, seconds=3.0)
    assert cli.main(["replay", path, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["identical"] is True
    bare = tmp_path / "bare.jsonl"
    bare.write_text(json.dumps({"kind": "header"}) + "\n" + json.dumps({"state": "ready"}) + "\n")
    assert cli.main(["replay", str(bare)]) == 2
    assert "no replayable ticks" in capsys.readouterr().err


def test_replay_tallies_the_touchdown_hold_check(robot, tmp_path):
    """With touch-down on, replay reports the hold check's windows: how long the contacts
    of feet that took the load read open, against ``hold_open_s`` (what to set it by
    from a walk recorded with the robot's own sensors). Contacts that flicker open one
    read in three come close; none is lost. Without touch-down there is no tally."""
    cfg = robot.with_touchdown(enabled=True)
    rng = np.random.default_rng(11)
    path = str(tmp_path / "run.jsonl")
    _record_run(cfg, path, seconds=6.0, contacts=lambda t: rng.random(6) < 0.67)
    _, recs = read_log(path)
    rep = replay(cfg, recs)
    hc = rep["hold_check"]
    assert hc["windows"] >= 12 and hc["hold_open_s"] == cfg.touchdown.hold_open
    assert 0.0 < hc["open_s_p99"] <= hc["open_s_max"] < cfg.touchdown.hold_open
    assert hc["would_be_lost"] == 0
    assert replay(robot, recs)["hold_check"] is None
    # the same log against a tighter check: the tally is not cut short by it (its own
    # controller never trips), and it says how many windows that check would stop on
    tight = cfg.with_touchdown(hold_open=0.06)
    ht = replay(tight, recs)["hold_check"]
    assert ht["windows"] == hc["windows"] and ht["open_s_max"] == hc["open_s_max"]
    assert ht["would_be_lost"] > 0
