"""Supervisor: each fault gives its decision; latched faults stay until reset."""
import dataclasses
import math

import pytest

from hexapod.firmware_py import supervisor as sv
from hexapod.firmware_py.commands import Command
from hexapod.firmware_py.config import load_robot_config

P = dataclasses.replace(load_robot_config().supervisor, tilt_crouch=math.radians(30),
                        tilt_sit=math.radians(40), margin_min=0.0, margin_ticks=3,
                        ik_fault_ticks=2, imu_fault_ticks=4, bus_fault_ticks=2,
                        battery_low=6.6, battery_ticks=3, rated_pitch_ticks=1)
OK = sv.Observation(attitude_valid=True, on_feet=True, margin=0.05, voltage=8.0)


def feed(obs, n, s=None):
    s = s or sv.init_supervisor()
    d = None
    for _ in range(n):
        d = sv.supervise(P, s, obs)
    return s, d


def test_healthy_robot_may_walk(robot):
    p = robot.supervisor
    d = sv.supervise(p, sv.init_supervisor(), OK)
    assert d.action == sv.NONE and d.allows_walking and d.faults == ()


@pytest.mark.parametrize("change,ticks,fault,action", [
    (dict(imu_ok=False), 4, "imu", sv.SIT),
    (dict(bus_ok=False), 2, "bus", sv.HOLD),
    (dict(support_tilt=math.radians(45)), 1, "tilt", sv.SIT),
    (dict(slope=math.radians(50)), 1, "tilt", sv.SIT),
    (dict(margin=-0.001), 3, "margin", sv.HOLD),
    (dict(ik_ok=False), 2, "ik", sv.HOLD),
    (dict(voltage=6.0), 3, "battery", sv.SIT),
])
def test_latched_faults(change, ticks, fault, action):
    bad = OK._replace(**change)
    s, d = feed(bad, ticks - 1)
    assert d is None or fault not in d.faults          # not before N ticks in a row
    s, d = feed(bad, 1, s)
    assert fault in d.latched and d.action == action
    s, d = feed(OK, 10, s)                             # the cause went away: still latched
    assert fault in d.latched and d.action == action
    sv.clear_faults(s)
    s, d = feed(OK, 1, s)
    assert d.action == sv.NONE and d.faults == ()


def test_a_good_tick_resets_the_counters():
    s = sv.init_supervisor()
    for _ in range(10):
        d = sv.supervise(P, s, OK._replace(imu_ok=False))
        d = sv.supervise(P, s, OK)
    assert d.action == sv.NONE


def test_tilt_crouch_is_transient_and_ignored_without_attitude():
    s, d = feed(OK._replace(support_tilt=math.radians(33)), 1)
    assert d.action == sv.CROUCH and d.latched == ()
    s, d = feed(OK, 1, s)
    assert d.action == sv.NONE
    s, d = feed(OK._replace(attitude_valid=False, support_tilt=math.radians(80),
                            slope=math.radians(80)), 1)
    assert d.action == sv.NONE


def test_tipping_is_judged_against_the_support_not_gravity():
    """Issue 11: a body tilted 31 deg against gravity by a 31 deg roof under its feet
    is no tipping robot (before: CROUCH above 30 deg, and the crouch slid it down the
    roof); the same tilt against its own feet is."""
    roof = math.radians(31.0)
    on_roof = OK._replace(pitch=roof, slope=roof, support_tilt=0.0)
    s, d = feed(on_roof, 50)
    assert d.action == sv.NONE and d.faults == ()
    # the posture compensation levels the body 11 deg toward gravity: still fine
    s, d = feed(on_roof._replace(pitch=roof - math.radians(11), support_tilt=math.radians(11)), 5)
    assert d.action == sv.NONE and d.faults == ()
    # tilted against its feet (flat roof): crouch, then sit
    s, d = feed(OK._replace(support_tilt=math.radians(33)), 1)
    assert d.action == sv.CROUCH and "tilt_high" in d.faults
    s, d = feed(OK._replace(support_tilt=math.radians(41)), 1)
    assert d.action == sv.SIT and "tilt" in d.latched


def test_slope_beyond_the_rating_is_its_own_transient_fault():
    rated = P.rated_pitch
    s, d = feed(OK._replace(slope=rated - math.radians(0.5)), 3)
    assert d.faults == ()
    s, d = feed(OK._replace(slope=rated + math.radians(0.5)), 3, s)
    # not a stop: the controller keeps only the uphill walk (slope.uphill_only)
    assert d.faults == ("slope",) and d.action == sv.NONE and d.latched == ()
    s, d = feed(OK._replace(slope=rated - math.radians(0.5)), 1, s)
    assert d.faults == ()
    # far beyond anything a roof robot stands on: tipping or falling
    s, d = feed(OK._replace(slope=P.slope_sit + 0.01), 1, s)
    assert d.action == sv.SIT and "tilt" in d.latched and "slope" in d.faults


def test_turning_and_traversing_have_their_own_lower_ratings():
    """Issue 11: a turn commanded beyond rated_turn_pitch, a walk along the contour beyond
    rated_across_pitch (the roof's slope across the walking direction) are refused (the
    controller drops them; slope.across): transient faults while such a command stands,
    no stop."""
    assert P.rated_turn_pitch < P.rated_across_pitch < P.rated_pitch
    below = math.radians(0.5)
    both = OK._replace(turning=True, across=1.0)       # (along the contour of a steep roof)
    s, d = feed(both._replace(slope=P.rated_turn_pitch - below), 2)
    assert d.faults == ()
    s, d = feed(both._replace(slope=P.rated_turn_pitch + below), 2, s)
    assert d.faults == ("slope_turn",) and d.action == sv.NONE and d.latched == ()
    s, d = feed(both._replace(slope=P.rated_across_pitch + below), 2, s)
    assert d.faults == ("slope_across", "slope_turn") and d.action == sv.NONE
    s, d = feed(both._replace(slope=P.rated_pitch + below), 2, s)
    assert d.faults == ("slope", "slope_across", "slope_turn") and d.latched == ()
    # the same roof with a straight walk up (or standing): nothing to refuse
    s, d = feed(OK._replace(slope=P.rated_across_pitch + below), 1, s)
    assert d.faults == ()
    # once refused, a turn stays refused while it is commanded and the roof is within the
    # hysteresis of the rating (no turning in bursts on the noise)
    s, d = feed(both._replace(slope=P.rated_turn_pitch + below), 1)
    s, d = feed(both._replace(slope=P.rated_turn_pitch - below), 1, s)
    assert "slope_turn" in d.faults
    s, d = feed(both._replace(slope=P.rated_turn_pitch - 3 * below), 1, s)
    assert "slope_turn" not in d.faults
    s, d = feed(both._replace(slope=P.rated_turn_pitch + below), 1, s)
    s, d = feed(both._replace(slope=P.rated_turn_pitch - below, turning=False), 1, s)
    s, d = feed(both._replace(slope=P.rated_turn_pitch - below), 1, s)
    assert "slope_turn" not in d.faults                 # a new command: judged afresh
    # diagonally: the slope across the walk is sin(45 deg) of the pitch (the controller
    # gives the sine of the slope across the walk, Observation.across)

    def diagonal(pitch):
        return OK._replace(slope=pitch, across=math.sin(pitch) * math.sqrt(0.5))
    s, d = feed(diagonal(P.rated_across_pitch * 1.3), 1)
    assert d.faults == ()
    s, d = feed(diagonal(P.rated_across_pitch * 1.5), 1, s)
    assert d.faults == ("slope_across",)


def test_the_ratings_see_the_roof_pitch_filtered_on_the_feet():
    """Walking rocks the body +-2 deg at the step rate; the ratings see a first-order
    filter of rated_pitch_ticks ticks on the feet (a few ticks over the rating are no
    roof beyond it), the raw pitch off the feet (a stand-up is refused at once)."""
    p = dataclasses.replace(P, rated_pitch_ticks=50)
    over = OK._replace(slope=p.rated_pitch + math.radians(2))
    s = sv.init_supervisor()
    d = sv.supervise(p, s, OK._replace(slope=p.rated_pitch - math.radians(2)))
    for _ in range(10):                                 # 0.1 s over: filtered, no fault
        d = sv.supervise(p, s, over)
    assert "slope" not in d.faults
    for _ in range(100):                                # a second over: beyond the rating
        d = sv.supervise(p, s, over)
    assert "slope" in d.faults
    s = sv.init_supervisor()
    d = sv.supervise(p, s, over._replace(on_feet=False))    # off the feet: at once
    assert "slope" in d.faults


def test_margin_and_ik_only_count_on_feet():
    s, d = feed(OK._replace(on_feet=False, margin=-1.0, ik_ok=False), 10)
    assert d.action == sv.NONE


def test_expired_walk_command_holds_and_clears():
    s, d = feed(OK._replace(command_expired=True), 1)
    assert d.action == sv.HOLD and "command_timeout" in d.faults and not d.latched
    s, d = feed(OK, 1, s)
    assert d.action == sv.NONE


def test_most_severe_action_wins_and_five_leg_is_reported():
    s, d = feed(OK._replace(margin=-1.0, bus_ok=False, failed_leg=2, imu_ok=False), 4)
    assert d.action == sv.SIT and set(d.latched) == {"bus", "margin", "imu"}
    assert d.five_leg == 2


def test_command_ttl():
    c = Command(vy=0.1, t=10.0, ttl=0.2)
    assert not c.expired(10.2, 0.5) and c.expired(10.21, 0.5)
    assert Command(vy=0.1, t=10.0).expired(10.6, 0.5)
    with pytest.raises(ValueError, match="mode"):
        Command(mode="dance")
    with pytest.raises(ValueError, match="ttl"):
        Command(ttl=0.0)
    with pytest.raises(ValueError, match="leg"):
        Command(mode="fail_leg", leg=7)


def test_resending_reset_cannot_keep_a_dead_imu_from_latching():
    s = sv.init_supervisor()
    bad = OK._replace(imu_ok=False)
    latched_at = None
    for k in range(10):
        d = sv.supervise(P, s, bad)
        if "imu" in d.latched and latched_at is None:
            latched_at = k
        sv.clear_faults(s)                     # an operator (or a bug) spamming reset
    assert latched_at == P.imu_fault_ticks - 1     # latched on time despite the resets
    d = sv.supervise(P, s, bad)
    assert "imu" in d.latched                      # and again at once after each reset


def test_a_battery_that_is_never_read_stops_the_walk_until_a_reading_comes():
    p = dataclasses.replace(P, battery_unknown_ticks=5)
    s = sv.init_supervisor()
    for _ in range(4):
        d = sv.supervise(p, s, OK._replace(voltage=None))
    assert d.action == sv.NONE
    d = sv.supervise(p, s, OK._replace(voltage=None))
    assert d.action == sv.HOLD and "battery_unknown" in d.faults and not d.latched
    d = sv.supervise(p, s, OK)
    assert d.action == sv.NONE
