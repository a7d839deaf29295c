"""Hardware in the loop: the board / IMU emulators backed by the simulated robot.

Fast tests: the emulator's wire timing and servo backend hook (no simulator),
the IMU motion link, the physics backend's id / sign / zero mapping and chip
axes. Slow tests: the production service walks the simulated robot up a 4/12
roof for 2 s, in process (``tools.hil.walk_service``) and as systemd starts it,
against ``hexapod emulate board --physics`` in its own process behind a pty link.
"""
import dataclasses
import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from hexapod.drivers.emulate_board import BoardEmulator, ServoBackend
from hexapod.drivers.emulate_imu import MotionServer, RemoteMotion
from hexapod.drivers.muto_board import JointCodec, MutoBoard, MutoServoBus
from _support import free_udp_port  # noqa: E402

@pytest.fixture
def cfg(robot):
    return robot


pty_only = pytest.mark.skipif(not hasattr(os, "openpty"), reason="the board emulator needs a pty")


class Recorder(ServoBackend):
    def __init__(self):
        self.commands = []
        self.torques = []

    def command(self, angles, time_units, t):
        self.commands.append((dict(angles), time_units, t))

    def torque(self, ids, on, t):
        self.torques.append((sorted(ids), on))

    def read_angles(self):
        return {i: -i for i in range(1, 19)}

    def battery_percent(self):
        return 42


@pty_only
def test_board_emulator_hands_frames_to_the_backend_with_wire_timing(cfg):
    rec = Recorder()
    emu = BoardEmulator(backend=rec, baudrate=115200).start()
    try:
        board = MutoBoard(cfg, port=emu.device)
        board.inter_frame_gap = 0.0          # one 84-byte write: the frames queue on the wire
        bus = MutoServoBus(cfg, board)
        q = np.zeros((6, 3))
        t_write = time.monotonic()
        bus.write_joint_targets(q, 0.01)
        assert emu.wait_frames(6)
        deadline = time.monotonic() + 2
        while len(rec.commands) < 6 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(rec.commands) == 6
        # every servo commanded once, at the codec's degrees, with the time field
        got = {}
        for angles, tu, _ in rec.commands:
            got.update(angles)
            assert tu == 10
        cmd, _ = JointCodec(cfg).model_to_command(q)
        ids = np.array(cfg.servos.ids)
        assert got == {int(ids[leg, j]): int(cmd[leg, j]) for leg in range(6) for j in range(3)}
        # 14-byte frames at 10 bits / 115200 baud: 1.215 ms apart, the first one complete
        # no earlier than one frame time after the write
        times = [t for _, _, t in rec.commands]
        assert np.allclose(np.diff(times), 14 * 10 / 115200, rtol=1e-6)
        assert times[0] >= t_write + 14 * 10 / 115200 - 1e-4
        # reads come from the backend
        by_id = board.read_servo_angles()
        assert by_id == {i: -i for i in range(1, 19)}
        assert board.read_battery_percent() == 42
        n = emu.frames_received
        bus.set_torque(False)                  # the all-id frame, then 18 by id
        assert emu.wait_frames(n + 19)
        assert rec.torques[0] == (list(range(1, 19)), False)
        assert rec.torques[1:] == [([i], False) for i in range(1, 19)]
        board.close()
    finally:
        emu.stop()


def test_imu_motion_link_between_processes_and_its_failure(tmp_path):
    path = str(tmp_path / "imu")
    srv = MotionServer(lambda t: ((1.0, 2.0, 9.8), (0.1, -0.2, 0.3), (20.0, 0.0, -40.0)),
                       path).start()
    rm = RemoteMotion(path, timeout=0.5)
    try:
        a, g, m = rm(0.0)
        assert list(a) == [1.0, 2.0, 9.8] and list(g) == [0.1, -0.2, 0.3]
        assert list(m) == [20.0, 0.0, -40.0]
        srv.stop()
        with pytest.raises(OSError):           # an I2C error to the driver, not a hang
            rm(0.0)
    finally:
        rm.close()
        srv.stop()


# ----------------------------------------------------------------------- simulator

sim = pytest.mark.sim


@pytest.fixture
def mujoco():
    return pytest.importorskip("mujoco")


@sim
def test_physics_servos_map_ids_signs_and_zeros(cfg, mujoco):
    from hexapod.firmware_py import kinematics as kin
    from hexapod.sim_hal.realtime import RealTimeSim
    from hexapod.tools.hil import PhysicsServos, perturbed_sim
    # a config with mirrored signs and zeros: the backend must undo exactly the codec's map
    sign = np.array(cfg.servos.sign, float)
    sign[3:, 0] *= -1
    zero = np.array(cfg.servos.zero, float) + np.radians([[0, 3, -2]] * 6)
    c2 = dataclasses.replace(cfg, servos=dataclasses.replace(cfg.servos, sign=sign, zero=zero))
    rt = RealTimeSim(perturbed_sim(c2, "flat"))
    be = PhysicsServos(rt, c2)
    q = kin.standing_joint_angles(c2) + np.radians(np.arange(18).reshape(6, 3) * 0.5 - 4)
    cmd, _ = JointCodec(c2).model_to_command(q)
    ids = np.array(c2.servos.ids)
    be.command({int(ids[leg, j]): int(cmd[leg, j]) for leg in range(6) for j in range(3)},
               20, time.monotonic())
    (_, _, idx, target, mt), = rt._pending
    expect = JointCodec(c2).command_to_model(cmd).ravel()
    assert np.allclose(target, expect[idx]) and mt == pytest.approx(0.02)
    # read-back: the measured joints in the board's whole degrees
    meas = rt.joint_positions()
    back, _ = JointCodec(c2).model_to_command(meas)
    got = be.read_angles()
    assert {int(ids[leg, j]): int(back[leg, j]) for leg in range(6) for j in range(3)} == got
    assert be.battery_percent() == round(100 * rt.sim.battery.volts / 8.4)


@sim
def test_physics_imu_serves_the_chip_axes(cfg, mujoco):
    from hexapod.sim_hal.realtime import RealTimeSim
    from hexapod.tools.hil import PhysicsImu, perturbed_sim
    c = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)      # chip yawed 90 deg
    c2 = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, chip_to_body=c))
    rt = RealTimeSim(perturbed_sim(c2, "pitch-4/12", realism=False))
    a, g, m = PhysicsImu(rt, c2)(0.0)
    s = rt.imu_sample()
    assert np.allclose(c @ np.array(a), s.accel) and np.allclose(c @ np.array(m), s.mag)
    # standing on 4/12 (18.4 deg nose up): gravity has a forward component in the body
    assert s.accel[1] == pytest.approx(9.81 * math.sin(math.atan(4 / 12)), abs=0.3)


@sim
def test_perturbations_change_only_the_simulated_robot(cfg, mujoco):
    from hexapod.sim_hal import SimHal
    from hexapod.tools.hil import parse_perturb, perturbed_sim
    base = SimHal(cfg, "flat")
    same = perturbed_sim(cfg, "flat")
    assert np.array_equal(same.model.body_mass, base.model.body_mass)
    assert np.array_equal(same.model.actuator_gainprm, base.model.actuator_gainprm)
    p = perturbed_sim(cfg, "flat", perturb=parse_perturb(["mass=1.2,stiffness=0.7",
                                                          "friction=0.5"]))
    assert p.model.body_mass.sum() == pytest.approx(1.2 * base.model.body_mass.sum())
    assert p.model.actuator_gainprm[:, 0] == pytest.approx(0.7 * base.model.actuator_gainprm[:, 0])
    assert p.terrain.friction == 0.5 and base.terrain.friction != 0.5
    with pytest.raises(ValueError):
        parse_perturb(["mass=-1"])
    with pytest.raises(ValueError):
        parse_perturb(["colour=1"])


@sim
def test_realtime_sim_follows_the_wall_clock(cfg, mujoco):
    from hexapod.sim_hal.realtime import RealTimeSim
    from hexapod.tools.hil import perturbed_sim
    rt = RealTimeSim(perturbed_sim(cfg, "flat")).start()
    try:
        t0 = rt.sim_time()
        time.sleep(0.5)
        with rt.lock:
            st = float(rt.sim.data.time)
        assert rt.running and rt.error is None
        # within a few physics steps of the wall clock (generous: a loaded machine)
        assert st == pytest.approx(t0 + 0.5, abs=0.1)
    finally:
        rt.stop()
    assert not rt.running


# ----------------------------------------------------------------------- the service

@pytest.fixture(scope="module")
def hil_walk(robot, tmp_path_factory):
    """One 2 s walk of the production service on the physics emulator (read-back every
    2nd tick, for the replay), shared by the tests below."""
    pytest.importorskip("mujoco")
    if not hasattr(os, "openpty"):
        pytest.skip("the board emulator needs a pty")
    from hexapod.tools.hil import walk_service
    d = tmp_path_factory.mktemp("hil")
    return walk_service(robot, "pitch-4/12", vy=0.1, walk_s=2.0, log_dir=str(d),
                        readback_every=0.02)


@sim
@pytest.mark.slow
def test_service_walks_the_simulated_robot_in_process(hil_walk):
    out = hil_walk
    assert out["physics_error"] is None
    assert out["faults"] == [] and not out["fallen"], out
    # SIGINT sits it down; on the roof in place (torque kept until the HAL closes:
    # modes.sat_in_place, issue 11), on flat ground to the sitting pose and disarmed
    assert out["states"][0] == "disarmed" and out["final_state"] == "sitting", out
    assert "walking" in out["states"] and "sitting" in out["states"], out
    # 2 s at 0.1 m/s up the roof (plus the ramp down): it went up, not sideways
    assert 0.12 < out["distance_made_good_m"] < 0.35, out
    assert abs(out["lateral_drift_m"]) < 0.05, out
    # real time on a shared machine: most deadlines kept (the outcome is what counts)
    assert out["missed_deadlines"] < 0.2 * out["ticks"], out
    from hexapod.firmware_py.service.logformat import read_log
    header, recs = read_log(out["log"])
    assert header["physics"] is True and header["terrain"] == "pitch-4/12"
    assert header["readback_every"] == 0.02
    # the read-back while walking comes from the simulated servos (the log carries it)
    walking = [r for r in recs if r["state"] == "walking" and r["input"]["joints"]]
    assert len(walking) > 30
    err = [np.abs(np.array(r["input"]["joints"]) - np.array(r["targets"])).max()
           for r in walking]
    assert math.degrees(float(np.median(err))) < 10.0


def test_servo_fit_recovers_lag_and_offset():
    from hexapod.tools.replay_sim import servo_fit
    t = np.arange(0, 4, 0.01)
    phase = 2 * np.pi * t / 1.0
    targets = np.zeros((len(t), 6, 3))
    targets[:, :, 1] = 0.3 * np.sin(phase)[:, None]
    targets[:, :, 2] = 0.2 * np.cos(phase)[:, None]
    stance = (np.sin(phase) > 0)[:, None].repeat(6, 1)
    lag = 0.0215
    joints = np.zeros_like(targets)
    for j in range(3):
        for leg in range(6):
            joints[:, leg, j] = np.interp(t - lag, t, targets[:, leg, j])
    joints[:, :, 1] += np.where(stance, math.radians(-0.5), 0.0)
    taus, off = servo_fit(t, targets, t[10:], joints[10:], stance[10:])
    assert taus[1] == pytest.approx(lag, abs=0.0011) and taus[2] == pytest.approx(lag,
                                                                                  abs=0.0011)
    assert math.degrees(off[1]) == pytest.approx(-0.5, abs=0.05)
    assert abs(math.degrees(off[2])) < 0.05


@sim
@pytest.mark.slow
def test_replay_sim_flags_a_different_robot(hil_walk, robot, tmp_path):
    """The unperturbed simulator's replay of the service's log stays close; a replay on
    a slippery roof (the simulator now differs from the robot) is flagged."""
    from hexapod.firmware_py.service.logformat import read_log
    from hexapod.tools import replay_sim
    header, recs = read_log(hil_walk["log"])
    same = replay_sim.divergence(robot, recs, replay_sim.simulate(robot, header, recs))
    other = replay_sim.divergence(robot, recs, replay_sim.simulate(
        robot, header, recs, perturb={"friction": 0.5}))
    # the same states, up to a few transitions that fall on another tick (the gyro
    # calibration converges on other IMU samples)
    assert same["ticks_in_another_state"] < 0.15 * same["ticks"]
    assert same["summary"]["attitude_deg"]["rms"] < 5.0     # gross mismatch guard only
    h0, h1 = same["headline"]["value"], other["headline"]["value"]
    print("headline: same robot %.4f, slippery replay %.4f; states differ on %d ticks"
          % (h0, h1, same["ticks_in_another_state"]))
    # (a 2 s walk: the unperturbed figure is noisier than the 10 s study's ~0.01-0.03)
    assert h0 < 0.1 and h1 > 0.15 and h1 > 2 * h0, (h0, h1)
    # the command line: report, JSON and plot
    from hexapod.tools.cli import main
    png = str(tmp_path / "div.png")
    assert main(["replay", hil_walk["log"], "--sim", "--json", "--png", png]) == 0
    assert os.path.getsize(png) > 10000


@sim
@pytest.mark.slow
def test_plot_and_mcap_export_of_a_service_log(hil_walk, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    mcap = pytest.importorskip("mcap")
    from hexapod.firmware_py.service.logformat import read_log
    from hexapod.tools.cli import main
    from hexapod.tools.cmd_log import SCHEMAS
    png = str(tmp_path / "run.png")
    assert main(["plot", hil_walk["log"], "--png", png]) == 0
    import matplotlib.image
    img = matplotlib.image.imread(png)
    assert img.shape[0] > 500 and img.shape[1] > 500
    out = str(tmp_path / "run.mcap")
    assert main(["log", "export", hil_walk["log"], "--mcap", out]) == 0
    header, recs = read_log(hil_walk["log"])
    from mcap.reader import make_reader
    counts, joints, schemas = {}, None, {}
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = (schema.encoding, channel.message_encoding)
            if channel.topic == "/joints" and joints is None and json.loads(
                    message.data)["legs"][0]["readback_deg"] is not None:
                joints = json.loads(message.data)
        meta = list(reader.iter_metadata())
    assert set(counts) == set(SCHEMAS)
    assert all(n == len(recs) for n in counts.values()), counts
    assert all(v == ("jsonschema", "json") for v in schemas.values())
    assert joints is not None and len(joints["legs"]) == 6
    assert len(joints["legs"][0]["target_deg"]) == 3
    assert meta and meta[0].name == "hexapod.header"
    assert mcap is not None


def _lines(proc):
    q = queue.Queue()

    def pump():
        for line in proc.stdout:
            q.put(line)
        q.put(None)
    threading.Thread(target=pump, daemon=True).start()
    return q


def _wait(q, lines, text, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            line = q.get(timeout=max(0.01, end - time.monotonic()))
        except queue.Empty:
            return None
        if line is None:
            return None
        lines.append(line.rstrip())
        if text in line:
            return line
    return None




@sim
@pytest.mark.slow
@pty_only
def test_service_process_walks_the_robot_behind_a_pty_link(mujoco, tmp_path):
    """The /dev/muto way: the simulated robot in its own process behind a pty link, the
    service started as systemd starts it (--hardware --port), IMU over the link."""
    from hexapod.firmware_py.service.command_server import send_command
    link = str(tmp_path / "muto")
    port = free_udp_port()
    emu = subprocess.Popen([sys.executable, "-m", "hexapod.tools.cli", "emulate", "board",
                            "--link", link, "--physics", "--terrain", "pitch-4/12",
                            "--status-every", "0"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    svc = None
    elines, slines = [], []
    try:
        eq = _lines(emu)
        first = _wait(eq, elines, "physics: {", 60)
        assert first, elines
        start = json.loads(first.split("physics: ", 1)[1])
        svc = subprocess.Popen([sys.executable, "-m", "hexapod.tools.cli", "run", "--hardware",
                                "--port", link, "--imu-link", link + ".imu",
                                "--listen", "127.0.0.1:%d" % port, "--log-dir", str(tmp_path),
                                "--no-auth"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               bufsize=1)
        sq = _lines(svc)
        assert _wait(sq, slines, "state: disarmed", 30), slines
        send_command({"mode": "arm"}, "127.0.0.1", port)
        assert _wait(sq, slines, "state: ready", 30), slines
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            send_command({"vy": 0.1}, "127.0.0.1", port)
            time.sleep(0.05)
        for _ in range(10):
            send_command({"vy": 0.0}, "127.0.0.1", port)
            time.sleep(0.05)
        svc.send_signal(signal.SIGINT)                     # systemctl stop
        # on the roof it sits in place (issue 11): the service stops once it holds there
        assert _wait(sq, slines, "hexapod run: stopped in state sitting", 30), slines
        assert svc.wait(10) == 0
        assert not any("faults:" in line for line in slines), slines
        emu.send_signal(signal.SIGINT)
        last = None
        while True:
            line = _wait(eq, elines, "physics: {", 20)
            if line is None:
                break
            last = line
        assert last, elines
        end = json.loads(last.split("physics: ", 1)[1])
        assert emu.wait(10) == 0
    finally:
        for p in (svc, emu):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    assert not end["fallen"] and end["frames"] > 100 and end["imu_requests"] > 100
    dy = end["body"][1] - start["body"][1]
    assert 0.1 < dy < 0.4, (start, end)
    assert abs(end["body"][0] - start["body"][0]) < 0.05
