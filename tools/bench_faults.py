"""``hexapod bench faults [--only NAME ...] [--json]``: the fault-injection suite.

Every fault of issue 12 and the ones that already ended safely, end to end:
through the service's loop (``HalController``, as ``hexapod run`` runs it, with
the joint read-back thread) on

* the in-memory HAL with a simulated clock (``hal/fake.py``: fast, exact
  timing) for the controller-level faults (IMU values, tilt, battery,
  commands, legs, calibration), and
* the real driver stack on the emulators (board on a pty, IMU on the I2C
  register model, wall clock) for the faults of the links: serial garbage,
  unplug, replug, a board that stops draining its UART or answers no reads,
  I2C errors, an unplugged IMU chip, a second process on the port;
* the service's own parts: UDP floods, unauthenticated and replayed
  commands, hostile YAML, unsafe config values, board/file offsets that
  differ, a full disk, ``kill -9`` during a calibration save and during
  logging (in a child process).

Each fault reports the safe state reached and the time from the injection to
it (``time_s``; ``reaction_s``: to the first supervisor action). A fault
passes when the state expected for it is reached within its time limit.
To arm quickly the suite uses a 0.5 s gyro calibration (``attitude.
calibration_time_s``); everything else is the packaged config.
"""
import argparse
import dataclasses
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Dict, List, Optional

import numpy as np

SCENARIOS: Dict[str, Callable[..., Dict[str, Any]]] = {}


def scenario(name: str, kind: str, expect: str):
    def deco(fn):
        fn.kind, fn.expect = kind, expect
        SCENARIOS[name] = fn
        return fn
    return deco


def register(bsub: "argparse._SubParsersAction") -> None:
    s = bsub.add_parser("faults", help="fault-injection suite (safe state and time per fault)")
    s.add_argument("--only", nargs="*", default=None, metavar="NAME", help="run these only")
    s.add_argument("--list", action="store_true", help="list the faults")
    s.add_argument("--json", action="store_true", help="JSON output")
    s.set_defaults(func=run_faults_bench)


# --------------------------------------------------------------------------- sessions

class _Src:
    """Command source of a session: one-shot mode requests, and a joystick twist."""

    def __init__(self) -> None:
        self.next = None
        self.twist = None

    def __call__(self, t: float):
        from hexapod.firmware_py.commands import Command
        c, self.next = self.next, None
        if c is None and self.twist is not None:
            c = Command(vx=self.twist[0], vy=self.twist[1], ttl=0.5)
        return c


class Session:
    """A loop on a HAL: ``tick`` (simulated clock: instant; wall clock: paced)."""

    def __init__(self, cfg, hal, readback: bool, paced: bool) -> None:
        from hexapod.firmware_py.service import loop as floop
        self.cfg, self.hal, self.paced = cfg, hal, paced
        self.src = _Src()
        self.hc = floop.HalController(hal, cfg, self.src, auto_arm=False,
                                      readback_on_feet=readback)
        self.recs: List[Any] = []
        self.torque_seen = False
        self._deadline = None

    def tick(self):
        if self.paced:
            if self._deadline is None:
                self._deadline = self.hal.clock.now()
            self._deadline += self.cfg.dt
            self.hal.clock.sleep_until(self._deadline)
        else:
            self.hal.clock.advance(self.cfg.dt)
        rec = self.hc.tick(self.hal.clock.now())
        self.torque_seen = self.torque_seen or rec.torque
        self.recs.append(rec)
        return rec

    def run(self, seconds: float) -> Any:
        rec = None
        for _ in range(max(1, int(round(seconds / self.cfg.dt)))):
            rec = self.tick()
        return rec

    def arm(self, walk: bool = True, limit: float = 15.0) -> None:
        from hexapod.firmware_py.commands import Command
        self.src.next = Command(mode="arm")
        for _ in range(int(limit / self.cfg.dt)):
            if self.tick().state == "ready":
                break
        else:
            raise RuntimeError("never ready: %s" % (self.hc.state.sup.latched,))
        if walk:
            self.src.twist = (0.0, 0.05)
            self.run(1.0)

    def until(self, pred: Callable[[Any], bool], limit: float) -> Dict[str, Any]:
        """Tick until ``pred(rec)``; the time from now to it and to the first action."""
        t0 = self.hal.clock.now()
        reaction = None
        rec = None
        for _ in range(int(limit / self.cfg.dt) + 1):
            rec = self.tick()
            if reaction is None and rec.action != "none":
                reaction = rec.t - t0
            if pred(rec):
                return {"reached": True, "time_s": round(rec.t - t0, 3),
                        "reaction_s": None if reaction is None else round(reaction, 3),
                        "state": rec.state, "action": rec.action, "faults": list(rec.faults),
                        "torque": rec.torque, "frozen": rec.frozen}
        return {"reached": False, "time_s": None,
                "reaction_s": None if reaction is None else round(reaction, 3),
                "state": rec.state, "action": rec.action, "faults": list(rec.faults),
                "torque": rec.torque, "frozen": rec.frozen}

    def close(self) -> None:
        self.hc.close()
        self.hal.close()


def _fast_cfg(cfg):
    return dataclasses.replace(cfg, attitude=dataclasses.replace(cfg.attitude,
                                                                 calibration_time=0.5))


def fake_session(cfg, readback: bool = False, paced: bool = False) -> Session:
    from hexapod.firmware_py import controller as ctl
    from hexapod.hal.fake import fake_hal
    hal = fake_hal(initial=ctl.init_controller(cfg).params.q_sit)
    if paced:                         # the read-back thread runs in real time
        clock = hal.clock
        clock.sleep_until = lambda d, f=clock.sleep_until: (time.sleep(cfg.dt), f(d))
    return Session(cfg, hal, readback, paced)


def emulated_session(cfg, tmp: str, offsets: Optional[Dict[int, int]] = None) -> Session:
    """The real driver stack on the emulators, the board behind a /dev/muto-like link."""
    from hexapod.drivers.calibration import Calibration
    from hexapod.drivers.emulate_board import BoardEmulator
    from hexapod.drivers.emulate_imu import emulated_imu_bus
    from hexapod.drivers.hardware import MonotonicClock
    from hexapod.drivers.imu import make_imu
    from hexapod.drivers.muto_board import MutoBattery, MutoBoard, MutoServoBus
    from hexapod.hal.interfaces import Hal
    link = os.path.join(tmp, "muto-%d" % int(time.monotonic() * 1e6))
    emu = BoardEmulator(link=link).start()
    cal = Calibration(servo_offsets=dict(offsets or {}))
    board = MutoBoard(cfg, port=link)
    servos = MutoServoBus(cfg, board, cal)
    servos.on_close.append(emu.stop)
    bus = emulated_imu_bus(cfg.imu_hardware.chip, address=cfg.imu_hardware.address)
    imu = make_imu(cfg, bus=bus, calibration=cal.imu)
    battery = MutoBattery(board, background=True)
    servos.on_close.insert(0, battery.close)
    hal = Hal(clock=MonotonicClock(), servos=servos, imu=imu, battery=battery)
    s = Session(cfg, hal, readback=True, paced=True)
    s.emu, s.i2c = emu, bus      # type: ignore[attr-defined]
    return s


def DISARMED(r) -> bool:  # noqa: N802 - a predicate used like a constant
    return r.state == "disarmed" and not r.torque


def _tilt_imu(hal, deg: float) -> None:
    a = math.radians(deg)
    g = 9.80665
    hal.imu.script = lambda t: (np.array([0.0, g * math.sin(a), g * math.cos(a)]), np.zeros(3))


# --------------------------------------------------------------------------- controller level

@scenario("imu_i2c_errors", "fake", "sit, then disarmed")
def _imu_errors(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.hal.imu.fail_next = 10 ** 9
    return s.until(DISARMED, 15.0)


@scenario("imu_frozen", "fake", "sit, then disarmed")
def _imu_frozen(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    smp = s.hal.imu.read()
    s.hal.imu.read = lambda: smp
    return s.until(DISARMED, 15.0)


@scenario("imu_stale", "fake", "sit, then disarmed")
def _imu_stale(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    read, box = s.hal.imu.read, {"t": -1.0, "smp": None}

    def slow():                    # a new sample only every 0.3 s (> imu_stale_s)
        now = s.hal.clock.now()
        if now - box["t"] >= 0.3:
            box["t"], box["smp"] = now, read()
        return box["smp"]
    s.hal.imu.read = slow
    return s.until(DISARMED, 15.0)


@scenario("imu_nan_values", "fake", "sit, then disarmed (bug 2)")
def _imu_nan(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.hal.imu.script = lambda t: (np.array([np.nan, 0.0, 9.8]), np.zeros(3))
    return s.until(DISARMED, 15.0)


@scenario("imu_inf_values", "fake", "sit, then disarmed (bug 2)")
def _imu_inf(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.hal.imu.script = lambda t: (np.array([0.0, 0.0, 9.8]), np.array([np.inf, 0.0, 0.0]))
    return s.until(DISARMED, 15.0)


def _sat_in_place(r: Any) -> bool:
    """Sitting on a steep support: steps finished, feet held, torque on (modes.py)."""
    return r.state == "sitting" and r.torque and not r.gait_active


@scenario("tip_over", "fake", "sit in place, torque on (a 50 deg support)")
def _tip(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    _tilt_imu(s.hal, 50.0)
    return s.until(lambda r: _sat_in_place(r) and "tilt" in r.faults, 15.0)


@scenario("tilt_38_deg", "fake", "fault slope: the downhill walk stops, standing")
def _tilt38(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.src.twist = (0.0, -0.05)          # walking down the roof (it rises along +y)
    _tilt_imu(s.hal, 38.0)              # beyond the rated pitch (supervisor.rated_pitch_deg)
    return s.until(lambda r: "slope" in r.faults and r.state == "ready", 10.0)


@scenario("low_battery", "fake", "sit, then disarmed")
def _lowbat(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.hal.battery.volts = 6.0
    return s.until(DISARMED, 15.0)


@scenario("battery_unknown", "fake", "hold, not walking")
def _batunk(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.hal.battery.volts = None
    return s.until(lambda r: "battery_unknown" in r.faults and r.state == "ready", 15.0)


@scenario("low_battery_while_calibrating", "fake", "disarmed, torque never on (bug 1)")
def _lowbat_cal(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.hal.battery.volts = 5.0
    s.src.next = Command(mode="arm")
    r = s.until(lambda r: r.state == "disarmed" and "battery" in r.faults, 10.0)
    s.run(2.0)
    r["reached"] = r["reached"] and not s.torque_seen
    r["torque_ever_on"] = s.torque_seen
    return r


@scenario("tilted_35_deg_at_calibration", "fake", "disarmed, torque never on (bug 1)")
def _tilt_cal(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    _tilt_imu(s.hal, 35.0)
    s.src.next = Command(mode="arm")
    r = s.until(lambda r: r.state == "disarmed" and bool(r.faults), 10.0)
    s.run(2.0)
    r["reached"] = r["reached"] and not s.torque_seen
    r["torque_ever_on"] = s.torque_seen
    return r


@scenario("calibration_timeout", "fake", "disarmed (robot shaken while calibrating)")
def _caltimeout(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.hal.imu.script = lambda t: (np.array([0.0, 0.0, 9.8]),
                                  np.array([0.0, 0.0, 0.5 * math.sin(20 * t)]))
    s.src.next = Command(mode="arm")
    r = s.until(lambda r: r.state == "disarmed" and "calibration" in r.faults, 15.0)
    r["torque_ever_on"] = s.torque_seen
    return r


@scenario("no_joint_readback_at_arm", "fake", "disarmed, stand-up refused")
def _noreadback(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.hal.servos.readback = False
    s.src.next = Command(mode="arm")
    r = s.until(lambda r: r.state == "disarmed" and "readback" in r.faults, 10.0)
    r["torque_ever_on"] = s.torque_seen
    return r


@scenario("command_timeout", "fake", "the walk stops: ready")
def _cmdtimeout(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.src.twist = None                      # the joystick stops sending
    return s.until(lambda r: r.state == "ready", 5.0)


@scenario("operator_disarm", "fake", "disarmed at once")
def _disarm(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.arm()
    s.src.next = Command(mode="disarm")
    return s.until(DISARMED, 1.0)


@scenario("failed_leg", "fake", "five-leg gait, ready")
def _failleg(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.arm()
    s.src.twist = None
    s.src.next = Command(mode="fail_leg", leg=2)
    return s.until(lambda r: r.state == "ready" and r.failed_leg == 2, 15.0)


@scenario("second_failed_leg", "fake", "sit (in place: the five-leg tilt), torque on")
def _failleg2(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.arm(walk=False)
    s.src.next = Command(mode="fail_leg", leg=2)
    s.until(lambda r: r.state == "ready" and r.failed_leg == 2, 15.0)
    s.src.next = Command(mode="fail_leg", leg=4)
    # the five-leg compensation tilts the body ~8 deg against its feet while the fake
    # IMU stays level: the support is ~8 deg steep, so it sits in place (modes.py)
    return s.until(lambda r: _sat_in_place(r) and "legs" in r.faults, 20.0)


@scenario("servo_write_errors", "fake", "hold, targets frozen")
def _buswrite(cfg, tmp):
    s = fake_session(cfg)
    s.arm()
    s.hal.servos.fail_next = 10 ** 9
    return s.until(lambda r: "bus" in r.faults and r.frozen, 2.0)


@scenario("leg_ignores_its_frames", "fake+readback", "hold (tracking), not walking (bug 9)")
def _deadleg(cfg, tmp):
    s = fake_session(cfg, readback=True, paced=True)
    s.arm(walk=False)
    real, sit = s.hal.servos.read_joint_positions, s.hc.state.params.q_sit

    def dead():
        q = real()
        q[2] = sit[2]
        return q
    s.hal.servos.read_joint_positions = dead
    s.src.twist = (0.0, 0.05)
    return s.until(lambda r: "tracking" in r.faults and r.state == "ready", 5.0)


@scenario("board_answers_no_reads", "fake+readback", "hold, targets frozen (bug 9)")
def _noreads(cfg, tmp):
    from hexapod.hal.errors import BusError
    s = fake_session(cfg, readback=True, paced=True)
    s.arm()

    def mute():
        raise BusError("muto board: no valid reply to read 0x50 within 100 ms")
    s.hal.servos.read_joint_positions = mute
    return s.until(lambda r: "bus" in r.faults and r.frozen, 5.0)


@scenario("shutdown_request", "fake", "sit, then disarmed")
def _shutdown(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = fake_session(cfg)
    s.arm()
    s.src.twist = None
    s.src.next = Command(mode="sit")
    return s.until(DISARMED, 15.0)


# --------------------------------------------------------------------------- driver level

@scenario("serial_unplug", "emulators", "hold, targets frozen")
def _unplug(cfg, tmp):
    s = emulated_session(cfg, tmp)
    try:
        s.arm()
        s.emu.unplug()
        return s.until(lambda r: "bus" in r.faults and r.frozen, 3.0)
    finally:
        s.close()


@scenario("serial_replug", "emulators", "bus back; hold until reset, then walks")
def _replug(cfg, tmp):
    from hexapod.firmware_py.commands import Command
    s = emulated_session(cfg, tmp)
    try:
        s.arm()
        s.emu.unplug()
        s.until(lambda r: "bus" in r.faults, 3.0)
        s.emu.replug()
        t0 = s.hal.clock.now()
        s.src.twist = None
        r = s.until(lambda r: not r.frozen and r.state == "ready", 5.0)
        s.src.next = Command(mode="reset")
        s.run(0.2)
        s.src.twist = (0.0, 0.05)
        r2 = s.until(lambda r: r.state == "walking" and not r.faults, 5.0)
        r["reached"] = r["reached"] and r2["reached"]
        r["time_s"] = round(s.hal.clock.now() - t0, 3) if r["reached"] else None
        r["detail"] = "bus back after the replug, walking again after a reset"
        return r
    finally:
        s.close()


@scenario("serial_garbage", "emulators", "nothing: keeps walking, no fault")
def _garbage(cfg, tmp):
    s = emulated_session(cfg, tmp)
    try:
        s.arm()
        for _ in range(20):
            s.emu.send_garbage(200)
            s.emu.send_unsolicited()
            s.run(0.05)
        r = s.until(lambda r: True, 0.0)
        r["reached"] = r["state"] == "walking" and not r["faults"]
        return r
    finally:
        s.close()


@scenario("board_stops_draining_uart_3s", "emulators", "hold, targets frozen (bug 9)")
def _paused(cfg, tmp):
    s = emulated_session(cfg, tmp)
    try:
        s.arm()
        s.emu.paused = True
        r = s.until(lambda r: "bus" in r.faults and r.frozen, 3.0)
        s.emu.paused = False
        return r
    finally:
        s.close()


@scenario("i2c_errors", "emulators", "sit, then disarmed")
def _i2c(cfg, tmp):
    s = emulated_session(cfg, tmp)
    try:
        s.arm()
        s.i2c.fail_rate = 1.0
        return s.until(DISARMED, 15.0)
    finally:
        s.close()


@scenario("imu_chip_unplugged", "emulators", "sit, then disarmed")
def _chipgone(cfg, tmp):
    s = emulated_session(cfg, tmp)
    try:
        s.arm()
        s.i2c.devices.clear()
        return s.until(DISARMED, 15.0)
    finally:
        s.close()


@scenario("second_process_opens_the_port", "emulators", "refused: EBUSY (bug 10)")
def _secondopen(cfg, tmp):
    s = emulated_session(cfg, tmp)
    try:
        s.arm(walk=False)
        real = os.path.realpath(s.emu.device)
        t0 = time.monotonic()
        if os.geteuid() == 0:
            os.chmod(real, 0o666)
        pid = os.fork()
        if pid == 0:
            code = 3
            try:
                if os.geteuid() == 0:
                    os.setuid(65534)
                fd = os.open(real, os.O_RDWR | os.O_NOCTTY)
                os.write(fd, b"\xff\xff")
                code = 0
            except OSError as exc:
                code = 1 if exc.errno == 16 else 2
            finally:
                os._exit(code)
        _, status = os.waitpid(pid, 0)
        code = os.WEXITSTATUS(status)
        r = s.until(lambda r: True, 0.0)
        r.update(reached=code == 1 and r["state"] == "ready", time_s=round(
            time.monotonic() - t0, 3), detail={0: "opened and wrote", 1: "EBUSY",
                                               2: "failed otherwise"}.get(code, "?"))
        return r
    finally:
        s.close()


# --------------------------------------------------------------------------- service level

def _result(ok: bool, t0: float, state: str, detail: Any = None) -> Dict[str, Any]:
    return {"reached": bool(ok), "time_s": round(time.monotonic() - t0, 3), "reaction_s": None,
            "state": state, "detail": detail}


@scenario("udp_flood_then_disarm", "service", "ticks kept, disarm heard (bug 3)")
def _flood(cfg, tmp):
    from hexapod.firmware_py.service import auth
    from hexapod.firmware_py.service.command_server import CommandReceiver
    key = os.urandom(32)
    s = fake_session(cfg, paced=True)
    s.arm(walk=False)
    rx = CommandReceiver(s.hal.clock, port=0, key=key)
    s.hc.command_source = rx
    code = ("import socket,sys,time\ns=socket.socket(socket.AF_INET,socket.SOCK_DGRAM)\n"
            "a=('127.0.0.1',int(sys.argv[1]));e=time.monotonic()+2.0;n=0\n"
            "while time.monotonic()<e and n<3000000:\n    s.sendto(b'x'*64,a);n+=1\n")
    flood = subprocess.Popen([sys.executable, "-c", code, str(rx.address[1])])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        time.sleep(0.2)
        t0 = s.hal.clock.now()
        w0 = time.monotonic()
        n0 = len(s.recs)
        reached = False
        for _ in range(150):
            if (len(s.recs) - n0) % 5 == 0:
                tx.sendto(auth.sign_command(key, {"mode": "disarm"})[0], rx.address)
            r = s.tick()
            if r.state == "disarmed":
                reached = True
                break
        wall = time.monotonic() - w0
        ticks = len(s.recs) - n0
        return {"reached": reached and wall < ticks * cfg.dt * 1.5 + 0.1,
                "time_s": round(s.hal.clock.now() - t0, 3), "reaction_s": None,
                "state": s.recs[-1].state, "detail": "%d ticks in %.2f s wall under the flood"
                % (ticks, wall)}
    finally:
        flood.kill()
        flood.wait()
        tx.close()
        rx.close()
        s.close()


@scenario("unauthenticated_and_replayed_commands", "service", "ignored: robot stays ready")
def _unauth(cfg, tmp):
    from hexapod.firmware_py.service import auth
    from hexapod.firmware_py.service.command_server import CommandReceiver
    key = os.urandom(32)
    s = fake_session(cfg)
    s.arm(walk=False)
    rx = CommandReceiver(s.hal.clock, port=0, key=key)
    s.hc.command_source = rx
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        t0 = time.monotonic()
        signed, _ = auth.sign_command(key, {"vy": 0.05, "ttl": 0.5})
        tx.sendto(signed, rx.address)
        time.sleep(0.01)
        s.run(0.05)
        for data in (b'{"mode": "disarm"}', b'{"mode": "fail_leg", "leg": 1}',
                     auth.sign_command(os.urandom(32), {"mode": "disarm"})[0],
                     signed, auth.sign_command(key, {"mode": "disarm"}, ts=time.time() - 60)[0]):
            tx.sendto(data, rx.address)
        time.sleep(0.02)
        r = s.run(1.0)
        ok = r.state in ("ready", "walking") and r.torque and rx.received == 1
        return _result(ok, t0, r.state, "%d accepted, %d refused in userspace (+ dropped by the "
                       "kernel filter), %d replays" % (rx.received, rx.unauthenticated,
                                                       rx.verifier.replays))
    finally:
        tx.close()
        rx.close()
        s.close()


def _bomb() -> str:
    lines = ['a0: &a0 ["x","x","x","x","x","x","x","x","x"]']
    for i in range(1, 9):
        lines.append("a%d: &a%d [%s]" % (i, i, ",".join(["*a%d" % (i - 1)] * 9)))
    return "\n".join(lines) + "\n"


@scenario("yaml_alias_bomb_calibration", "service", "start refused at once (bug 5)")
def _bombcal(cfg, tmp):
    from hexapod.drivers.calibration import CalibrationError, load_calibration
    path = os.path.join(tmp, "bomb.yaml")
    with open(path, "w") as fh:
        fh.write(_bomb())
    t0 = time.monotonic()
    try:
        load_calibration(path)
        return _result(False, t0, "loaded")
    except CalibrationError as exc:
        return _result("alias" in str(exc), t0, "refused", str(exc)[:80])


@scenario("unsafe_config_values", "service", "config refused (bug 8)")
def _badcfg(cfg, tmp):
    from hexapod.firmware_py.config import ConfigError, default_config_path, load_robot_config
    text = open(default_config_path()).read()
    t0 = time.monotonic()
    refused = []
    for old, new in (("  rate_hz: 100\n", "  rate_hz: 100\n  rate_hz: 1000\n"),
                     ("command_ttl_s: 0.5 ", "command_ttl_s: 60 "),
                     ("battery_low_v: 6.6", "battery_low_v: 0"),
                     ("tilt_sit_deg: 40", "tilt_sit_deg: 90"),
                     ("imu_fault_ticks: 5", "imu_fault_ticks: 100000")):
        path = os.path.join(tmp, "robot.yaml")
        with open(path, "w") as fh:
            fh.write(text.replace(old, new, 1))
        try:
            load_robot_config(path)
        except ConfigError:
            refused.append(new.strip().split("\n")[-1])
    return _result(len(refused) == 5, t0, "refused", refused)


@scenario("truncated_calibration_file", "service", "start refused (bug 8)")
def _trunc(cfg, tmp):
    from hexapod.drivers.calibration import (Calibration, CalibrationError, load_calibration,
                                             save_calibration)
    path = os.path.join(tmp, "cal.yaml")
    save_calibration(path, Calibration(servo_offsets={i: 1 for i in range(1, 19)}))
    text = open(path).read()
    t0 = time.monotonic()
    with open(path, "w") as fh:
        fh.write(text[:text.index("complete")])
    try:
        load_calibration(path)
        return _result(False, t0, "loaded")
    except CalibrationError as exc:
        return _result(True, t0, "refused", str(exc).splitlines()[-1][:80])


@scenario("board_offsets_differ_from_file", "emulators", "start refused (bug 7)")
def _offsets(cfg, tmp):
    from hexapod.drivers.calibration import Calibration
    from hexapod.drivers.hardware import open_hardware_hal
    from hexapod.hal.errors import HalError
    t0 = time.monotonic()
    try:
        hal = open_hardware_hal(cfg, calibration=Calibration(servo_offsets={7: 0}), emulate=True,
                                check_offsets=True, emulator_offsets={7: 12})
        hal.close()
        return _result(False, t0, "started")
    except HalError as exc:
        return _result("servo 7" in str(exc), t0, "refused", str(exc)[:90])


@scenario("disk_full_telemetry", "service", "service runs on and closes cleanly (bug 6)")
def _diskfull(cfg, tmp):
    from hexapod.firmware_py.service import runner
    s = fake_session(cfg)
    hal = s.hal
    log_dir = os.path.join(tmp, "full")
    os.makedirs(log_dir, exist_ok=True)
    import builtins
    real_open = builtins.open
    t0 = time.monotonic()

    class Full:
        """The disk fills up after the header: writes, the last flush and close fail."""
        closed = False

        def __init__(self):
            self.n = 0

        def write(self, text):
            self.n += 1
            if self.n > 1:
                raise OSError(28, "No space left on device")

        def flush(self):
            if self.n > 1:
                raise OSError(28, "No space left on device")

        def fileno(self):
            return 0

        def close(self):
            self.closed = True
            raise OSError(28, "No space left on device")

    def full_open(path, *a, **kw):
        if str(path).startswith(log_dir) and str(path).endswith(".jsonl"):
            return Full()
        return real_open(path, *a, **kw)
    builtins.open = full_open
    old_out = sys.stdout
    try:
        sys.stdout = open(os.devnull, "w")
        opts = runner.ServiceOptions(source="fake", listen=("127.0.0.1", 0), log_dir=log_dir,
                                     duration=0.5, no_auth=True, auto_arm=True)
        code = runner.serve(hal, cfg, opts)
        return _result(code == 0, t0, "stopped, exit %d" % code,
                       "disk full after the header: the loop ran, the HAL was closed")
    except Exception as exc:  # noqa: BLE001 - a failure is the result
        return _result(False, t0, "crashed", "%s: %s" % (type(exc).__name__, exc))
    finally:
        builtins.open = real_open
        sys.stdout.close()
        sys.stdout = old_out


_SAVER = """
import sys
from hexapod.drivers.calibration import Calibration, save_calibration
path = sys.argv[1]
k = 0
while True:
    k += 1
    save_calibration(path, Calibration(servo_offsets={i: k % 400 for i in range(1, 19)}))
"""

_LOGGER = """
import sys, time
from hexapod.firmware_py.service.telemetry import TelemetryWriter
w = TelemetryWriter(sys.argv[1], flush_interval=0.001)
i = 0
while True:
    i += 1
    w.put({"i": i, "pad": "x" * 300})
    if i % 50 == 0:
        time.sleep(0.001)
"""


def _kill9(code: str, path: str, seconds: float) -> None:
    p = subprocess.Popen([sys.executable, "-c", code, path])
    time.sleep(seconds)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()


@scenario("kill9_during_calibration_save", "service", "old or new complete file")
def _kill_cal(cfg, tmp):
    from hexapod.drivers.calibration import Calibration, load_calibration, save_calibration
    path = os.path.join(tmp, "kill-cal.yaml")
    # the old complete file: on a loaded machine the saver may be killed before its first
    # save (its imports took over 0.6 s once), and a missing file read as "corrupt"
    save_calibration(path, Calibration(servo_offsets={i: 0 for i in range(1, 19)}))
    t0 = time.monotonic()
    ok = True
    for k in range(5):
        _kill9(_SAVER, path, 0.6 + 0.13 * k)
        try:
            cal = load_calibration(path)
            ok = ok and len(set(cal.servo_offsets.values())) == 1 and len(cal.servo_offsets) == 18
        except Exception:  # noqa: BLE001
            ok = False
    return _result(ok, t0, "readable" if ok else "corrupt", "5 kills")


@scenario("kill9_during_logging", "service", "log readable (torn last line skipped)")
def _kill_log(cfg, tmp):
    from hexapod.firmware_py.service.logformat import read_log
    t0 = time.monotonic()
    ok, n = True, 0
    for k in range(3):
        path = os.path.join(tmp, "kill-log-%d.jsonl" % k)
        _kill9(_LOGGER, path, 0.8 + 0.11 * k)
        try:
            _, recs = read_log(path)
            n += len(recs)
        except Exception:  # noqa: BLE001
            ok = False
    return _result(ok and n > 0, t0, "readable" if ok else "corrupt", "%d records kept" % n)


# --------------------------------------------------------------------------- run

def run_suite(cfg, only: Optional[List[str]] = None) -> Dict[str, Any]:
    cfg = _fast_cfg(cfg)
    out = []
    with tempfile.TemporaryDirectory(prefix="hexapod-faults-") as tmp:
        for name, fn in SCENARIOS.items():
            if only and name not in only:
                continue
            w0 = time.monotonic()
            try:
                r = fn(cfg, tmp)
            except Exception as exc:  # noqa: BLE001 - a crash is a failed fault
                r = {"reached": False, "time_s": None, "state": "error",
                     "detail": "%s: %s" % (type(exc).__name__, exc)}
            r = dict(r)
            r.update(fault=name, kind=fn.kind, expect=fn.expect, passed=bool(r.get("reached")),
                     wall_s=round(time.monotonic() - w0, 2))
            out.append(r)
    return {"bench": "faults", "faults": len(out), "passed": sum(r["passed"] for r in out),
            "results": out}


def run_faults_bench(args: argparse.Namespace) -> int:
    from hexapod.firmware_py.config import load_robot_config
    if args.list:
        for name, fn in SCENARIOS.items():
            print("%-40s %-14s %s" % (name, fn.kind, fn.expect))
        return 0
    rep = run_suite(load_robot_config(args.config), args.only)
    if args.json:
        print(json.dumps(rep, indent=2, default=str))
    else:
        for r in rep["results"]:
            print("%-4s %-40s -> %-12s %6s s   (%s)" % (
                "ok" if r["passed"] else "FAIL", r["fault"], r.get("state"),
                "-" if r.get("time_s") is None else "%.2f" % r["time_s"], r["expect"]))
        print("%d/%d faults ended safely" % (rep["passed"], rep["faults"]))
    return 0 if rep["passed"] == rep["faults"] else 1
