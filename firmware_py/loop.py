"""Fixed-rate control loop over a ``hexapod.hal.Hal`` (no concrete I/O here).

Timing (``RateLoop``)
    Deadlines are absolute: tick k is due at ``t0 + k * period`` on
    ``hal.clock`` (``sleep_until``), so timing errors never accumulate. When a
    tick finishes so late that one or more whole deadlines have passed, those
    ticks are **skipped and counted** (``overruns``) and the loop re-aligns to
    the most recent deadline: one late tick, never a burst of catch-up ticks.
    Every tick gets the **real measured** ``dt`` (clock time since the previous
    tick), which is what the filters and the gait integrate. The lateness of
    each tick (wake-up time minus its deadline) goes into a histogram
    (``JITTER_BINS_US``).

Controller loop (``run``)
    Reads the IMU, battery and (while disarmed/calibrating) the joint
    positions through the HAL, calls ``controller.step``, writes the 18 joint
    targets with ``move_time = period`` and switches torque when the state
    machine says so. HAL errors (``ImuError``, ``BusError``) become
    observations for the supervisor, never exceptions out of the loop.
"""
import math
import time
from typing import Any, Callable, Dict, List, Optional

from hexapod.hal.errors import HalError

from . import controller as ctl
from .commands import Command

#: upper edges of the lateness histogram bins, microseconds (last bin: beyond)
JITTER_BINS_US = (50, 100, 200, 500, 1000, 2000, 5000, 10000)


class LoopStats:
    """Counters of a loop run (plain attributes; ``as_dict`` for JSON)."""

    def __init__(self, period: float):
        self.period = period
        self.ticks = 0
        self.overruns = 0               # skipped deadlines
        self.late_ticks = 0             # ticks that started after their deadline + 1/2 period
        self.max_late = 0.0             # s
        self.hist = [0] * (len(JITTER_BINS_US) + 1)
        self.dt_min = math.inf
        self.dt_max = 0.0
        self.t_start = 0.0
        self.t_end = 0.0
        self.t_ready: Optional[float] = None
        self.final_state = ""
        self.faults: tuple = ()
        self.compute_max = 0.0          # s, wall-clock time of the slowest step
        self.imu_errors = 0
        self.bus_errors = 0

    def add_lateness(self, late: float) -> None:
        us = late * 1e6
        for i, edge in enumerate(JITTER_BINS_US):
            if us < edge:
                self.hist[i] += 1
                break
        else:
            self.hist[-1] += 1
        if late > self.max_late:
            self.max_late = late
        if late > 0.5 * self.period:
            self.late_ticks += 1

    def as_dict(self) -> Dict[str, Any]:
        labels = ["<%dus" % e for e in JITTER_BINS_US] + [">=%dus" % JITTER_BINS_US[-1]]
        return {
            "period_s": self.period, "ticks": self.ticks, "overruns": self.overruns,
            "late_ticks": self.late_ticks, "max_late_s": self.max_late,
            "jitter_histogram": dict(zip(labels, self.hist)),
            "dt_min_s": self.dt_min if self.ticks > 1 else None,
            "dt_max_s": self.dt_max if self.ticks > 1 else None,
            "t_start": self.t_start, "t_end": self.t_end, "t_ready": self.t_ready,
            "final_state": self.final_state, "faults": list(self.faults),
            "compute_max_s": self.compute_max, "imu_errors": self.imu_errors,
            "bus_errors": self.bus_errors,
        }


class RateLoop:
    """Absolute-deadline fixed-rate scheduler on a HAL ``Clock``.

    ``run(tick)`` calls ``tick(now, dt)`` once per period until it returns
    False (or ``max_ticks``). ``dt`` is the measured time since the previous
    tick (0 on the first).
    """

    def __init__(self, clock, period: float):
        if not period > 0:
            raise ValueError("loop period must be > 0 s, got %r" % (period,))
        self.clock = clock
        self.period = float(period)
        self.stats = LoopStats(self.period)

    def run(self, tick: Callable[[float, float], bool], max_ticks: Optional[int] = None
            ) -> LoopStats:
        clock, period, st = self.clock, self.period, self.stats
        deadline = clock.now()
        st.t_start = deadline
        prev = None
        while max_ticks is None or st.ticks < max_ticks:
            clock.sleep_until(deadline)
            now = clock.now()
            late = now - deadline
            if late >= period:                     # whole periods missed: skip them
                missed = int(late // period)
                st.overruns += missed
                deadline += missed * period
                late = now - deadline
            st.add_lateness(max(late, 0.0))
            dt = 0.0 if prev is None else now - prev
            if prev is not None:
                st.dt_min = min(st.dt_min, dt)
                st.dt_max = max(st.dt_max, dt)
            prev = now
            st.ticks += 1
            keep = tick(now, dt)
            st.t_end = now
            deadline += period
            if keep is False:
                break
        return st


def run(hal, cfg, command_source: Callable[[float], Optional[Command]], duration: float,
        on_tick: Optional[Callable[[Dict[str, Any], Any], None]] = None,
        arm_timeout: float = 30.0, controller: Optional[str] = None,
        swing: Optional[str] = None, gait_kind: Optional[str] = None,
        state: Optional[ctl.ControllerState] = None) -> LoopStats:
    """Arm, stand up, then walk ``duration`` s with ``command_source``; return the stats.

    command_source -- ``f(t_since_ready) -> Command or None``; the loop stamps
                      each command with the current clock time (``t``), so a
                      source only says what it wants now. Return a Command with
                      ``mode="sit"`` to finish sitting (the loop then runs until
                      disarmed or ``duration`` ends).
    on_tick        -- ``f(record, state)`` after every tick (telemetry:
                      ``record`` is the controller record plus ``compute_s``)
    arm_timeout    -- s of clock time allowed to reach ``ready``
    The loop stops early if the controller ends up disarmed after being ready,
    or with a latched fault before ready.
    """
    period = cfg.dt
    loop = RateLoop(hal.clock, period)
    st = loop.stats
    s = state if state is not None else ctl.init_controller(cfg, controller, swing, gait_kind)
    box = {"torque": None, "bus_ok": True, "t_ready": None, "armed": False}
    perf = time.perf_counter

    def tick(now: float, dt: float) -> bool:
        try:
            imu = hal.imu.read()
        except HalError:
            imu = None
            st.imu_errors += 1
        try:
            volts = hal.battery.voltage()
        except HalError:
            volts = None
        joints = None
        if s.mode in (ctl.DISARMED, ctl.CALIBRATING):
            try:
                joints = hal.servos.read_joint_positions()
            except HalError:
                joints = None
        sample = ctl.Sample(t=now, imu=imu, bus_ok=box["bus_ok"], joints=joints, voltage=volts)
        if box["t_ready"] is None:
            cmd = None
            if not box["armed"]:
                cmd = Command(mode="arm", t=now)
                box["armed"] = True
        else:
            cmd = command_source(now - box["t_ready"])
            if cmd is not None and cmd.t != now:
                cmd = Command(vx=cmd.vx, vy=cmd.vy, yaw_rate=cmd.yaw_rate, mode=cmd.mode, t=now,
                              ttl=cmd.ttl, leg=cmd.leg)
        c0 = perf()
        _, targets, rec = ctl.step(s, sample, cmd, dt)
        c1 = perf()
        rec["compute_s"] = c1 - c0
        if rec["compute_s"] > st.compute_max:
            st.compute_max = rec["compute_s"]
        torque = rec["torque"]
        try:
            if torque != box["torque"]:
                if torque or box["torque"] is not None:
                    hal.servos.set_torque(torque)
                box["torque"] = torque
            if torque:
                hal.servos.write_joint_targets(targets, period)
            box["bus_ok"] = True
        except HalError:
            box["bus_ok"] = False
            st.bus_errors += 1
        if box["t_ready"] is None and s.mode == ctl.READY:
            box["t_ready"] = now
            st.t_ready = now
        if on_tick is not None:
            on_tick(rec, s)
        if box["t_ready"] is None:
            if s.sup.latched or now - st.t_start > arm_timeout:
                return False
            return True
        if s.mode == ctl.DISARMED:
            return False
        return now - box["t_ready"] < duration

    loop.run(tick)
    st.final_state = s.mode
    st.faults = s.decision.faults
    return st
