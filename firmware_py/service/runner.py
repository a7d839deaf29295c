"""The onboard service (``hexapod run``): the controller loop on a HAL it is handed.

``serve(hal, cfg, opts)`` runs the fixed-rate controller loop on ``hal``
until stopped; the caller (``tools/cmd_run.py``, the composition root)
chooses and opens the HAL and parses the command line. The robot does
nothing until an operator arms it (``opts.auto_arm`` arms at start):
commands are signed JSON datagrams on UDP (``command_server.py``, ``auth.py``;
a key is required unless ``no_auth`` on the loopback), each acknowledged with
the state after the tick that took it.

Observability: every fault is logged as it appears and clears, bus / IMU loss
and recovery, refused arms, telemetry errors, and a status line every
``status_interval`` s (``_Monitor``); systemd is told READY, fed its watchdog
every tick and given a STATUS (``sdnotify.py``). The joints are read back on
a thread (``readback.py``): a dead leg or a mute board become faults.

Shutdown (SIGINT / SIGTERM, e.g. ``systemctl stop``): the controller is asked
to sit, the loop runs until it is disarmed or, on a roof, has sat in place
(``modes.sat_in_place``; at most ``--sit-timeout`` s), then the HAL is closed
(the board driver sends its stop frame only if the servos are still powered:
on a roof that drops the torque of the held stance, and the body falls onto
the roof -- 56-107 mm down 4/12-8/12 in the simulator, docs/method.md). An operator's disarm is still heard while it sits. A
second signal stops at once. An exception inside the loop cannot sit the robot down (the
controller is what failed): the HAL is closed at once (stop frame, port
released) and the exception re-raised, so systemd logs it and restarts the
service, which waits, disarmed, for the operator. Telemetry (every tick, JSON
lines with the inputs, for ``hexapod replay``) goes to ``--log-dir`` off the
control thread, rotated and capped; a disk that cannot take it disables
telemetry, never the robot, and every step of the shutdown runs even if one
fails (``_close_all``).
"""
import os
import signal
import sys
import time
from typing import Any, Callable, NamedTuple, Optional, Tuple

from .. import controller as ctl
from .. import modes
from ..commands import Command
from . import auth, sdnotify
from . import loop as floop
from .command_server import CommandReceiver
from .logformat import replay_record
from .telemetry import TelemetryWriter


class ServiceError(Exception):
    """The service cannot start (the HAL is closed): one clear message for the operator."""


class ServiceOptions(NamedTuple):
    """What ``hexapod run`` asks of the service (see ``tools/cmd_run.py``)."""
    source: str                         # "hardware" or "emulator": logs and messages
    listen: Tuple[str, int]             # UDP command address
    log_dir: Optional[str] = None       # telemetry (JSON lines), one file per run
    auto_arm: bool = False
    duration: Optional[float] = None    # s, None: until stopped
    sit_timeout: float = 12.0           # s allowed to sit down on shutdown
    controller: Optional[str] = None
    swing: Optional[str] = None
    readback_every: Optional[float] = None   # s, joint read-back while on its feet (log only)
    header: Optional[dict] = None            # extra telemetry header fields (e.g. terrain)
    observer: Optional[Callable[[Any], None]] = None   # f(TickOutput) after every tick
    key_file: Optional[str] = None      # command key (auth.py); None with no_auth only
    no_auth: bool = False               # plain JSON commands (loopback only)
    status_interval: float = 5.0        # s between status lines
    log_max_mb: float = 1024.0          # telemetry directory cap (oldest runs deleted)
    log_file_mb: float = 64.0           # telemetry file rotation size


class _Stop:
    """Signal handler state: the first signal asks to sit, a second one to stop now."""

    def __init__(self) -> None:
        self.requested = 0

    def __call__(self, signum, frame) -> None:
        self.requested += 1


def _log(text: str, err: bool = False) -> None:
    """One line to the journal (stdout / stderr); a broken stdout never ends the loop."""
    try:
        print(text, file=sys.stderr if err else sys.stdout, flush=True)
    except (OSError, ValueError):
        pass


def _loopback(host: str) -> bool:
    return host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")


def _open_key(opts: ServiceOptions) -> Optional[bytes]:
    if opts.no_auth:
        if not _loopback(opts.listen[0]):
            raise ServiceError("--no-auth is allowed on the loopback only (listening on %s): "
                               "anyone on the network could drive the robot" % opts.listen[0])
        return None
    try:
        return auth.load_key(opts.key_file or auth.DEFAULT_KEY_FILE)
    except auth.KeyFileError as exc:
        raise ServiceError(str(exc)) from None


class _Monitor:
    """What the service says in its log: state changes, every fault as it happens, bus
    loss and recovery, refused arms, overruns, and a status line every few seconds."""

    def __init__(self, hc, rl, rx, writer, interval: float, notifier) -> None:
        self.hc, self.rl, self.rx, self.writer = hc, rl, rx, writer
        self.interval = interval
        self.notifier = notifier
        self.state = None
        self.faults = ()  # type: Tuple[str, ...]
        self.bus_down = False
        self.bus_errors = 0
        self.imu_down = False
        self.imu_errors = 0
        self.overruns = 0
        self.t_status = None  # type: Optional[float]
        self.telemetry_error = None  # type: Optional[str]

    def __call__(self, rec, state) -> None:
        hc = self.hc
        if rec.state != self.state:
            self.state = rec.state
            _log("state: %s%s" % (rec.state, "  faults: " + ", ".join(rec.faults)
                                  if rec.faults else ""))
        if rec.faults != self.faults:
            latched = state.sup.latched
            for f in rec.faults:
                if f not in self.faults:
                    _log("fault: %s (%s) %s" % (f, rec.action, latched.get(f, "")))
            for f in self.faults:
                if f not in rec.faults:
                    _log("fault cleared: %s" % f)
            self.faults = rec.faults
        if not hc.bus_healthy and not self.bus_down:
            self.bus_down = True
            _log("bus: servo bus failed: %s" % hc.last_bus_error)
        elif hc.bus_healthy and self.bus_down:
            self.bus_down = False
            _log("bus: servo bus back (%d failed transfers in all)"
                 % (hc.bus_errors + hc.readback_errors))
        if hc.imu_errors > self.imu_errors and not self.imu_down:
            self.imu_down = True
            _log("imu: read failed: %s" % hc.last_imu_error)
        elif hc.imu_errors == self.imu_errors and self.imu_down:
            self.imu_down = False
            _log("imu: reads back (%d failed in all)" % hc.imu_errors)
        self.imu_errors = hc.imu_errors
        cmd = hc.last_command
        if cmd is not None and cmd.mode == "arm" and rec.state == "disarmed":
            _log("arm refused: %s" % ("latched faults: " + ", ".join(
                "%s (%s)" % (k, v) for k, v in sorted(state.sup.latched.items()))
                if state.sup.latched else "not disarmed"))
        w = self.writer
        if w is not None and w.error is not None and str(w.error) != self.telemetry_error:
            self.telemetry_error = str(w.error)
            _log("telemetry: write failed (%s); the robot keeps running, records are dropped"
                 % self.telemetry_error, err=True)
        now = rec.t
        if self.t_status is None:
            self.t_status = now
        elif now - self.t_status >= self.interval:
            self.t_status = now
            self.status(rec)

    def status(self, rec) -> str:
        st, hc, rx = self.rl.stats, self.hc, self.rx
        volts = hc.last_sample.voltage if hc.last_sample is not None else None
        text = ("status: state=%s faults=%s overruns=%d (+%d) jitter_p99=%.2fms "
                "compute_max=%.2fms battery=%s commands=%d rejected=%d unauthenticated=%d%s"
                % (rec.state, ",".join(rec.faults) or "-", st.overruns, st.overruns - self.overruns,
                   st.jitter_p99() * 1e3, hc.compute_max * 1e3,
                   "%.2fV" % volts if volts is not None else "unknown", rx.received, rx.rejected,
                   rx.unauthenticated,
                   "" if self.writer is None else " telemetry_dropped=%d" % self.writer.dropped))
        self.overruns = st.overruns
        _log(text)
        self.notifier.status(text[len("status: "):])
        return text


def serve(hal, cfg, opts: ServiceOptions) -> int:
    """Run the service on ``hal`` (owned from here on: closed on every way out).

    ServiceError (HAL already closed) if it cannot start: foot contacts the
    robot lacks, the command address taken, no usable command key.
    """
    rx = None
    notifier = sdnotify.Notifier()
    try:
        floop.check_contacts(cfg, hal)
        key = _open_key(opts)
        rx = CommandReceiver(hal.clock, opts.listen[0], opts.listen[1], key=key,
                             log=_log)
    except (ValueError, OSError) as exc:
        _close_all(None, rx, None, hal, notifier)
        raise ServiceError(str(exc)) from None
    except BaseException:
        _close_all(None, rx, None, hal, notifier)
        raise
    writer = _open_telemetry(cfg, opts)
    session = _Session(hal, rx, opts)
    old = {sig: signal.signal(sig, session.stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    _log("hexapod run: %s%s, commands on udp://%s:%d (%s)%s" % (
        opts.source,
        ", foot sensors %s" % cfg.foot_sensors.kind if cfg.foot_sensors.enabled else "",
        rx.address[0], rx.address[1],
        "authenticated" if key is not None else "NOT authenticated: --no-auth",
        ", telemetry %s" % writer.path if writer else ""))

    def on_tick(rec, state) -> None:
        if opts.observer is not None:
            opts.observer(rec)
        if writer is not None:
            writer.put(replay_record(rec, hc))      # inputs + targets: hexapod replay
        rx.send_acks(rec)
        monitor(rec, state)
        notifier.watchdog(rec.t)

    hc = session.hc = floop.HalController(
        hal, cfg, session.source, controller=opts.controller, swing=opts.swing,
        on_tick=on_tick, auto_arm=opts.auto_arm, readback_on_feet=True,
        monitor_readback=opts.readback_every)
    rl = floop.RateLoop(hal.clock, cfg.dt)
    floop.set_thread_switch_interval()
    floop.freeze_heap()
    monitor = _Monitor(hc, rl, rx, writer, opts.status_interval, notifier)
    session.t0 = hal.clock.now()
    notifier.ready("state %s, commands on %s:%d" % (hc.state.mode, rx.address[0],
                                                    rx.address[1]))
    try:
        stats = rl.run(session.tick)
    except BaseException:
        # A bug in the loop: the controller cannot sit the robot down any more.
        # Closing the bus releases the port (and sends stop if torque is on).
        _log("hexapod run: loop failed, stopping the robot", err=True)
        raise
    finally:
        notifier.stopping()
        for sig, handler in old.items():
            signal.signal(sig, handler)
        _close_all(hc, rx, writer, hal, notifier)
    _log("hexapod run: stopped in state %s after %d ticks (%d overruns, compute max %.2f ms, "
         "%d commands, %d rejected, %d unauthenticated%s)%s"
         % (hc.state.mode, stats.ticks, stats.overruns, hc.compute_max * 1e3, rx.received,
            rx.rejected, rx.unauthenticated,
            ", %d foot sensor faults" % hc.feet_errors if cfg.foot_sensors.enabled else "",
            "" if writer is None or writer.error is None
            else "; telemetry incomplete: %s" % writer.error))
    return 0


def _open_telemetry(cfg, opts: ServiceOptions) -> Optional[TelemetryWriter]:
    """The run's telemetry log in ``opts.log_dir`` (None: no directory, or it cannot be
    written -- the robot is safer running without telemetry than not running)."""
    if not opts.log_dir:
        return None
    name = time.strftime("run-%Y%m%d-%H%M%S.jsonl")
    try:
        return TelemetryWriter(os.path.join(opts.log_dir, name), header={
            "config": cfg.source, "source": opts.source,
            "controller": opts.controller or cfg.posture.controller,
            "swing": opts.swing or cfg.gait.swing, "gait": cfg.gait.type,
            "foot_sensors": cfg.foot_sensors.kind, "readback_every": opts.readback_every,
            **(opts.header or {})},
            max_file_bytes=int(opts.log_file_mb * (1 << 20)),
            max_total_bytes=int(opts.log_max_mb * (1 << 20)))
    except OSError as exc:
        _log("hexapod run: telemetry disabled: cannot write %s: %s"
             % (opts.log_dir, exc.strerror or exc), err=True)
        return None


class _Session:
    """The command source and the stop rules of one service run: a first signal (or
    ``opts.duration``, or a broken command link) sits the robot down, a second one, or
    the sit taking longer than ``opts.sit_timeout``, ends the loop at once."""

    def __init__(self, hal, rx, opts: ServiceOptions) -> None:
        self.hal, self.rx, self.opts = hal, rx, opts
        self.stop = _Stop()
        self.sit_sent: Optional[float] = None
        self.hc: Any = None
        self.t0 = 0.0

    def source(self, t_since_ready: float) -> Optional[Command]:
        stop = self.stop
        try:
            cmd = self.rx.poll()
        except Exception as exc:  # noqa: BLE001 - the command path must not end the loop
            # no operator link any more: no command this tick, and sit down
            if not stop.requested:
                _log("hexapod run: command receiver failed (%s: %s), sitting down"
                     % (type(exc).__name__, exc), err=True)
                stop.requested = 1
            cmd = None
        if stop.requested:
            if self.sit_sent is None:
                self.sit_sent = self.hal.clock.now()
                return Command(mode="sit")
            # shutting down: an operator's disarm (e-stop) is still heard, twists are not
            return cmd if cmd is not None and cmd.mode == "disarm" else None
        return cmd

    def tick(self, now: float, dt: float) -> bool:
        opts, stop = self.opts, self.stop
        self.hc.tick(now, dt)
        mode = self.hc.state.mode
        if opts.duration is not None and now - self.t0 >= opts.duration and not stop.requested:
            stop.requested = 1
        if stop.requested:
            if stop.requested > 1 or mode == ctl.DISARMED or modes.sat_in_place(self.hc.state):
                return False
            if self.sit_sent is not None and now - self.sit_sent > opts.sit_timeout:
                _log("hexapod run: not sat down after %.0f s, closing anyway" % opts.sit_timeout,
                     err=True)
                return False
        return True


def _close_all(hc, rx, writer, hal, notifier) -> None:
    """Release everything; one failure (a full disk on the last flush) never keeps the
    HAL from being closed (torque off / stop frame, port released)."""
    first = tuple(x.close for x in (hc,) if x is not None)     # its read-back thread
    for close in (first + (hal.close,)
                  + tuple(x.close for x in (rx, writer, notifier) if x is not None)):
        try:
            close()
        except Exception as exc:  # noqa: BLE001 - the next one must still run
            _log("hexapod run: error while closing: %s: %s" % (type(exc).__name__, exc),
                 err=True)
