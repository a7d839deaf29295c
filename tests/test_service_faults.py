"""Issue #12: faults that did not end safely (each test failed on the main it started from)."""
import math
import os
import time

import numpy as np
import pytest

from hexapod.firmware_py import controller as ctl
from hexapod.firmware_py.commands import Command
from hexapod.hal.types import ImuSample

G = 9.80665


def _imu(t, tilt_deg=0.0, nan=False):
    a = math.radians(tilt_deg)
    acc = np.array([0.0, G * math.sin(a), G * math.cos(a)])
    if nan:
        acc = np.array([float("nan"), 0.0, G])
    return ImuSample(t=t, accel=acc, gyro=np.zeros(3))


def _run(s, n, t0, imu=lambda t: _imu(t), volts=8.0, cmd=None):
    recs = []
    t = t0
    for _ in range(n):
        t += s.params.cfg.dt
        smp = ctl.Sample(t=t, imu=imu(t), bus_ok=True, joints=s.params.q_sit.copy(),
                         voltage=volts)
        recs.append(ctl.step(s, smp, cmd, s.params.cfg.dt))
        cmd = None
    return recs, t


def test_bug1_low_battery_latched_while_calibrating_never_powers_up(robot):
    s = ctl.init_controller(robot)
    recs, t = _run(s, 1, 0.0, cmd=Command(mode="arm"), volts=5.0)
    assert recs[-1].state == "calibrating"
    recs, t = _run(s, int(6.0 / robot.dt), t, volts=5.0)
    assert "battery" in recs[-1].faults
    assert all(not r.torque for r in recs), "torque went on with a latched battery fault"
    assert all(r.state in ("calibrating", "disarmed") for r in recs)
    assert recs[-1].state == "disarmed"


def test_bug1_a_low_battery_not_yet_latched_when_calibration_ends_refuses_too(robot):
    import dataclasses
    fast = dataclasses.replace(robot, attitude=dataclasses.replace(robot.attitude,
                                                                   calibration_time=0.5))
    s = ctl.init_controller(fast)
    recs, t = _run(s, 1, 0.0, cmd=Command(mode="arm"), volts=5.0)
    recs, t = _run(s, int(3.0 / robot.dt), t, volts=5.0)
    assert all(not r.torque for r in recs)
    assert recs[-1].state == "disarmed" and "stand_up" in recs[-1].faults


def test_bug1_tilted_beyond_the_rating_at_the_end_of_calibration_does_not_stand_up(robot):
    """Issue 11: the check is the roof pitch against supervisor.rated_pitch_deg (32), no
    longer the world tilt against tilt_crouch_deg (30): 38 deg is refused, 31 is not."""
    s = ctl.init_controller(robot)
    tilted = lambda t: _imu(t, 38.0)  # noqa: E731
    recs, t = _run(s, 1, 0.0, imu=tilted, cmd=Command(mode="arm"))
    recs, t = _run(s, int(6.0 / robot.dt), t, imu=tilted)
    assert all(not r.torque for r in recs), "stood up tilted 38 deg"
    assert recs[-1].state == "disarmed" and "stand_up" in recs[-1].faults
    assert "slope" in recs[-1].faults
    s = ctl.init_controller(robot)
    rated = lambda t: _imu(t, 31.0)  # noqa: E731
    recs, t = _run(s, 1, 0.0, imu=rated, cmd=Command(mode="arm"))
    recs, t = _run(s, int(6.0 / robot.dt), t, imu=rated)
    assert recs[-1].state == "ready", (recs[-1].state, recs[-1].faults)


def test_bug2_non_finite_imu_samples_are_an_imu_fault(robot):
    s = ctl.init_controller(robot)
    recs, t = _run(s, 1, 0.0, cmd=Command(mode="arm"))
    for _ in range(2000):
        recs, t = _run(s, 1, t)
        if recs[-1].state == "ready":
            break
    assert recs[-1].state == "ready"
    recs, t = _run(s, 50, t, imu=lambda t: _imu(t, nan=True))
    assert "imu" in recs[-1].faults
    assert recs[-1].action == "sit"


# --------------------------------------------------------------------------- bug 4, bug 6
from hexapod.firmware_py.service import loop as floop  # noqa: E402
from hexapod.firmware_py.service import runner  # noqa: E402
from hexapod.hal.errors import BusError as HalBusError  # noqa: E402
from hexapod.hal.fake import fake_hal  # noqa: E402


class _Src:
    def __init__(self):
        self.next = None

    def __call__(self, t):
        c, self.next = self.next, None
        return c


class _Rx:
    received = rejected = unauthenticated = 0


class _Notifier:
    def status(self, text):
        pass


def _monitored(robot, hal):
    src = _Src()
    hc = floop.HalController(hal, robot, src, auto_arm=False)
    rl = floop.RateLoop(hal.clock, robot.dt)
    mon = runner._Monitor(hc, rl, _Rx(), None, 1.0, _Notifier())
    hc.on_tick = mon

    def run(seconds):
        end = hal.clock.now() + seconds
        while hal.clock.now() < end:
            hal.clock.advance(robot.dt)
            rl.stats.add_lateness(0.0)
            hc.tick(hal.clock.now())
    return hc, src, run


def test_bug4_bus_loss_faults_and_a_refused_arm_reach_the_log(robot, capsys):
    hal = fake_hal(initial=ctl.init_controller(robot).params.q_sit)
    hc, src, run = _monitored(robot, hal)
    src.next = Command(mode="arm")
    for _ in range(600):
        run(0.01)
        if hc.state.mode == "ready":
            break
    assert hc.state.mode == "ready"
    hal.servos.fail_next = 10 ** 6                      # USB unplugged
    run(0.5)
    out = capsys.readouterr().out
    assert "bus: servo bus failed: fake bus: injected failure" in out
    assert "fault: bus (hold) 3 consecutive servo-bus failures" in out
    hal.servos.fail_next = 0
    run(0.1)
    assert "bus: servo bus back" in capsys.readouterr().out
    hal.battery.volts = None
    run(robot.supervisor.battery_unknown_ticks * robot.dt + 1.5)
    out = capsys.readouterr().out
    assert "fault: battery_unknown" in out and "battery=unknown" in out
    assert "status: state=ready" in out and "jitter_p99=" in out
    src.next = Command(mode="disarm")
    run(0.1)
    src.next = Command(mode="arm")                      # the bus fault is still latched
    run(0.1)
    out = capsys.readouterr().out
    assert "arm refused: latched faults: bus (3 consecutive servo-bus failures)" in out


class _Closing:
    def __init__(self, fail=False):
        self.closed = False
        self.fail = fail

    def close(self):
        self.closed = True
        if self.fail:
            raise OSError(28, "No space left on device")


def test_bug6_a_failing_close_never_keeps_the_hal_open(capsys):
    hal, rx, writer, notifier = _Closing(), _Closing(True), _Closing(True), _Closing()
    runner._close_all(None, rx, writer, hal, notifier)
    assert hal.closed and rx.closed and writer.closed and notifier.closed
    assert "No space left on device" in capsys.readouterr().err


def test_bug6_an_unwritable_log_dir_disables_telemetry_and_still_closes_the_hal(
        robot, tmp_path, capsys):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    hal = fake_hal(initial=ctl.init_controller(robot).params.q_sit)
    closed = []
    hal_close = hal.close
    hal.close = lambda: (closed.append(True), hal_close())  # type: ignore[assignment]
    opts = runner.ServiceOptions(source="fake", listen=("127.0.0.1", 0),
                                 log_dir=str(blocker / "logs"), duration=0.3, no_auth=True)
    assert runner.serve(hal, robot, opts) == 0
    captured = capsys.readouterr()
    assert "telemetry disabled" in captured.err and closed


# --------------------------------------------------------------------------- bug 7
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="the board emulator needs a pty")
def test_bug7_board_and_file_offsets_that_differ_stop_the_service_start(robot):
    from hexapod.drivers.calibration import Calibration
    from hexapod.drivers.hardware import open_hardware_hal
    from hexapod.hal.errors import HalError
    cal = Calibration(servo_offsets={i: 0 for i in range(1, 19)}, source="cal.yaml")
    # kill -9 between `hexapod calibrate` writing servo 7's offset to the board and the
    # file save: the board has 12, the file still 0
    with pytest.raises(HalError, match=r"differ from cal.yaml .*servo 7: 12/0"):
        open_hardware_hal(robot, calibration=cal, emulate=True, check_offsets=True,
                          emulator_offsets={7: 12})
    hal = open_hardware_hal(robot, calibration=cal, emulate=True, check_offsets=True)
    hal.close()


# --------------------------------------------------------------------------- bug 10
@pytest.mark.skipif(not hasattr(os, "openpty"), reason="the board emulator needs a pty")
def test_bug10_the_serial_port_is_tty_exclusive_not_only_flocked():
    import errno
    from hexapod.drivers.emulate_board import BoardEmulator
    from hexapod.drivers.transport import SerialTransport, tty_is_exclusive
    with BoardEmulator() as emu:
        tr = SerialTransport(emu.device, exclusive=True, low_latency=False)
        try:
            assert tr.tty_exclusive and tty_is_exclusive(tr._ser.fileno())
            if os.geteuid() == 0:
                # root (CAP_SYS_ADMIN) may still open an exclusive tty: try as nobody
                real = os.path.realpath(emu.device)
                os.chmod(real, 0o666)
                pid = os.fork()
                if pid == 0:                      # child: nobody, a plain open()
                    code = 3
                    try:
                        os.setuid(65534)
                        os.close(os.open(real, os.O_RDWR | os.O_NOCTTY))
                        code = 0
                    except OSError as exc:
                        code = 1 if exc.errno == errno.EBUSY else 2
                    finally:
                        os._exit(code)
                _, status = os.waitpid(pid, 0)
                assert os.WEXITSTATUS(status) == 1, "a plain open() was allowed (or failed " \
                    "otherwise): status %d" % os.WEXITSTATUS(status)
        finally:
            tr.close()


# --------------------------------------------------------------------------- bug 9
def _ready(robot, hal, readback=True):
    """Arm and stand up, in real time: the read-back thread (which also gives the
    stand-up its start pose) runs on the wall clock."""
    src = _Src()
    hc = floop.HalController(hal, robot, src, auto_arm=False, readback_on_feet=readback)
    src.next = Command(mode="arm")
    for _ in range(1000):
        time.sleep(robot.dt)
        hal.clock.advance(robot.dt)
        hc.tick(hal.clock.now())
        if hc.state.mode == "ready":
            return hc, src
    raise AssertionError("never ready: %s" % (hc.state.sup.latched,))


def _paced(robot, hal, hc, src, seconds, cmd=None):
    """Ticks paced in real time (the read-back thread runs in real time)."""
    end = time.monotonic() + seconds
    recs = []
    while time.monotonic() < end:
        if cmd is not None:
            src.next = Command(vx=cmd[0], vy=cmd[1], ttl=0.5)
        time.sleep(robot.dt)
        hal.clock.advance(robot.dt)
        recs.append(hc.tick(hal.clock.now()))
    return recs


def test_bug9_a_board_that_answers_no_reads_is_a_bus_fault_within_seconds(robot):
    hal = fake_hal(initial=ctl.init_controller(robot).params.q_sit)
    hc, src = _ready(robot, hal)
    try:
        def no_reply():
            raise HalBusError("muto board: no valid reply to read 0x50 within 100 ms")
        hal.servos.read_joint_positions = no_reply
        recs = _paced(robot, hal, hc, src, 2.5, cmd=(0.0, 0.05))
        assert "bus" in recs[-1].faults and recs[-1].frozen
        t_fault = next(i for i, r in enumerate(recs) if "bus" in r.faults) * robot.dt
        assert t_fault < 2.0
        assert "board answers no reads" in hc.last_bus_error
    finally:
        hc.close()


def test_bug9_a_leg_whose_servos_ignore_their_frames_is_found(robot):
    hal = fake_hal(initial=ctl.init_controller(robot).params.q_sit)
    hc, src = _ready(robot, hal)
    try:
        frozen = hc.state.params.q_sit          # it never stood up
        real = hal.servos.read_joint_positions

        def dead_leg():
            q = real()
            q[2] = frozen[2]                      # leg 2 stays where it sat
            return q
        hal.servos.read_joint_positions = dead_leg
        recs = _paced(robot, hal, hc, src, 2.0)
        assert "tracking" in recs[-1].faults, recs[-1].faults
        assert "leg 2" in hc.state.sup.latched["tracking"]
    finally:
        hc.close()


def test_bug9_healthy_read_backs_on_the_feet_raise_nothing(robot):
    hal = fake_hal(initial=ctl.init_controller(robot).params.q_sit)
    hc, src = _ready(robot, hal)
    try:
        recs = _paced(robot, hal, hc, src, 1.5, cmd=(0.0, 0.05))
        assert recs[-1].faults == () and hc.readback.reads >= 3
    finally:
        hc.close()
