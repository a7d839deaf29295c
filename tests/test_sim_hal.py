"""SimHal: standing, sensors, bus behaviour, determinism, ground truth."""
import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from hexapod.firmware_py import kinematics as kin  # noqa: E402
from hexapod.hal import Hal  # noqa: E402
from hexapod.sim_hal import SimHal  # noqa: E402
from hexapod.sim_hal.metrics import TruthLog, summarize  # noqa: E402

G = 9.80665


def hold_standing(sim, seconds, log=None):
    q = kin.standing_joint_angles(sim.cfg)
    clock = sim.hal.clock
    deadline = clock.now()
    for _ in range(int(round(seconds / 0.01))):
        sim.hal.imu.read()
        sim.hal.servos.write_joint_targets(q, 0.01)
        deadline += 0.01
        clock.sleep_until(deadline)
        if log is not None:
            log.record(sim)


def tripod(sim, seconds):
    from hexapod.tools.sim_runs import TripodOpenLoop, run_loop
    run_loop(sim.cfg, sim, TripodOpenLoop(sim.cfg, sim), seconds)


@pytest.mark.parametrize("terrain", ["flat", "pitch-6/12"])
def test_stands_20_s_without_falling_or_creeping(robot, terrain):
    sim = SimHal(robot, terrain=terrain, seed=0)
    assert isinstance(sim.hal, Hal)
    log = TruthLog()
    log.record(sim, force=True)
    hold_standing(sim, 20.0, log)
    s = summarize(log, sim.terrain)
    assert s["duration_s"] == pytest.approx(20.0)
    assert not s["fell"]
    # 20 s standing: body 2.0 / 5.2 mm, feet 4.1 / 6.7 mm on flat / 6/12 with the servos'
    # lost motion (0.5 / 0.5 mm before issue #15; docs/simulation.md "Numerics")
    assert s["creep_mm"] < 8.0, s
    assert s["foot_creep_mm"] < 10.0, s
    assert s["feet_in_contact_mean"] == 6.0


def test_accelerometer_reads_gravity_along_body_z_at_rest(robot):
    robot = robot.with_sim(imu_accel_bias=0.0, imu_accel_scale=0.0, imu_gyro_scale=0.0,
                           imu_misalignment=0.0)          # noise only (errors: test_sim_fidelity)
    sim = SimHal(robot, terrain="flat", seed=1)
    hold_standing(sim, 0.5)
    acc = np.mean([sim.hal.imu.read().accel for _ in range(1)], axis=0)
    samples = []
    for _ in range(50):
        hold_standing(sim, 0.01)
        samples.append(sim.hal.imu.read().accel)
    acc = np.mean(samples, axis=0)
    assert acc[2] == pytest.approx(G, abs=0.02)
    assert np.hypot(acc[0], acc[1]) < 0.02
    # noise is there (realism) but small
    assert 0.005 < np.std(np.array(samples)[:, 2]) < 0.05


def test_orientation_and_gravity_match_the_roof_pitch(robot):
    pitch = math.atan(6 / 12)
    sim = SimHal(robot, terrain="pitch-6/12", seed=0, realism=False)
    hold_standing(sim, 1.0)
    rx, ry, rz = kin.angles_xyz(sim.truth.imu_orientation())
    assert rx == pytest.approx(pitch, abs=math.radians(0.5))
    assert abs(ry) < 1e-3 and abs(rz) < 1e-3
    assert np.allclose(sim.truth.body_angles(), [rx, ry, rz], atol=1e-9)
    acc = sim.hal.imu.read().accel
    # specific force in {c}: R^T (0, 0, g) -> (0, g sin(pitch), g cos(pitch))
    assert acc == pytest.approx([0.0, G * math.sin(pitch), G * math.cos(pitch)], abs=0.02)


def test_ground_truth_at_rest(robot):
    sim = SimHal(robot, terrain="pitch-4/12", seed=0)
    hold_standing(sim, 0.5)
    tr = sim.truth
    f = tr.foot_forces()
    assert tr.foot_contacts().all()
    assert f.sum(axis=0) == pytest.approx([0, 0, robot.mass.total * G], abs=0.05)
    feet = tr.foot_positions()
    surface = sim.terrain.height(feet[:, 0], feet[:, 1])
    r = robot.geometry.foot_radius / math.cos(math.atan(4 / 12))   # vertical offset of a sphere centre
    assert feet[:, 2] - surface == pytest.approx(np.full(6, r), abs=5e-4)
    assert np.all(np.abs(tr.foot_clearance()) < 5e-4)
    assert np.abs(tr.joint_positions() - kin.standing_joint_angles(robot)).max() < math.radians(1)
    assert np.all(np.abs(tr.joint_torques()) < robot.servos.stall_torque)
    cog = tr.cog()
    assert cog[2] > feet[:, 2].max() and not tr.fallen()
    # the roof's friction is the one used (priority), not the max of the pair
    fr = [sim.data.contact[i].friction[0] for i in range(sim.data.ncon)]
    assert len(fr) >= 6 and np.allclose(fr, sim.terrain.friction)
    assert tr.power() < 0.05


def test_bus_clamps_quantises_and_delays(robot):
    # the wire time only, no jitter (the latency distribution: test_sim_fidelity)
    robot = robot.with_sim(bus_latency=84 * 10 / 115200, bus_jitter=0.0)
    sim = SimHal(robot, terrain="flat", seed=0)
    bus = sim.hal.servos
    q = kin.standing_joint_angles(robot).copy()
    q[0, 0] = math.radians(80)          # beyond the coxa limit
    q[1, 1] = math.radians(-30.4)
    res = bus.write_joint_targets(q, 0.0)
    assert res.clamped[0, 0] and res.clamped.sum() == 1
    assert res.commanded_rad[0, 0] == pytest.approx(robot.joint_limits[0, 1])
    assert res.commanded_rad[1, 1] == pytest.approx(math.radians(-30.0))
    latency = sim.latency
    assert latency == pytest.approx(84 * 10 / 115200)
    before = sim.truth.joint_targets().ravel()
    sim.hal.clock.sleep_until(latency - 0.004)   # clock steps 2.5 ms
    assert np.array_equal(sim.truth.joint_targets().ravel(), before)
    sim.hal.clock.sleep_until(latency + 0.003)
    assert sim.truth.joint_targets()[0, 0] == pytest.approx(robot.joint_limits[0, 1])
    ideal = SimHal(robot, terrain="flat", seed=0, realism=False)
    r2 = ideal.hal.servos.write_joint_targets(q, 0.0)
    assert r2.commanded_rad[1, 1] == pytest.approx(math.radians(-30.4))
    assert ideal.truth.joint_targets()[1, 1] == pytest.approx(math.radians(-30.4))
    with pytest.raises(ValueError, match="finite"):
        bus.write_joint_targets(np.full((6, 3), np.nan), 0.01)


def test_move_time_ramps_the_set_point(robot):
    sim = SimHal(robot, terrain="flat", seed=0, realism=False)
    q0 = kin.standing_joint_angles(robot)
    q = q0.copy()
    q[:, 0] = math.radians(10)
    sim.hal.servos.write_joint_targets(q, 0.2)
    sim.hal.clock.sleep_until(0.1)
    assert sim.truth.joint_targets()[0, 0] == pytest.approx(math.radians(5), abs=math.radians(0.3))
    sim.hal.clock.sleep_until(0.3)
    assert sim.truth.joint_targets()[0, 0] == pytest.approx(math.radians(10))


def test_torque_off_collapses_and_fallen_detects_tipping(robot):
    sim = SimHal(robot, terrain="flat", seed=0)
    z0 = sim.truth.body_position()[2]
    sim.hal.servos.set_torque(False)
    sim.hal.clock.sleep_until(1.0)
    assert sim.truth.body_position()[2] < z0 - 0.03     # legs fold to the mechanical stops
    stop = robot.joint_limits[1, 0] - math.radians(sim.params.mechanical_margin_deg)
    # (within ~1 deg: with static friction the feet do not slide out as the body drops)
    assert sim.truth.joint_positions()[:, 1] == pytest.approx(np.full(6, stop), abs=0.02)
    tipped = SimHal(robot, terrain="pitch-2/12", seed=0)
    tipped.data.qpos[3:7] = [0.0, 1.0, 0.0, 0.0]      # upside down
    mujoco.mj_forward(tipped.model, tipped.data)
    assert tipped.truth.fallen()


def test_sitting_start(robot):
    sim = SimHal(robot, terrain="flat", seed=0, initial="sitting")
    assert sim.truth.body_contact() and sim.truth.fallen()
    assert not sim.truth.fallen(allow_body_contact=True)
    q = sim.hal.servos.read_joint_positions()
    assert q[:, 1] == pytest.approx(np.full(6, math.radians(-40)), abs=math.radians(1.5))


def _trajectory(robot, seed):
    sim = SimHal(robot, terrain="pitch-4/12", seed=seed)
    qs, imu = [], []
    for _ in range(4):
        tripod(sim, 0.5)
        qs.append(sim.data.qpos.copy())
        imu.append(sim.hal.imu.read().gyro.copy())
    return np.array(qs), np.array(imu), sim


def test_same_seed_same_trajectory_bit_for_bit(robot):
    q1, g1, s1 = _trajectory(robot, 7)
    q2, g2, _ = _trajectory(robot, 7)
    q3, g3, _ = _trajectory(robot, 8)
    assert np.array_equal(q1, q2) and np.array_equal(g1, g2)
    assert not np.array_equal(g1, g3)        # the seed drives the IMU noise and bias
    assert s1.truth.power() > 0.0
    assert s1.truth.body_position()[1] > s1.terrain.start[1] + 0.05   # the tripod walks


def test_bad_arguments(robot):
    with pytest.raises(ValueError, match="unknown terrain"):
        SimHal(robot, terrain="moon")
    with pytest.raises(ValueError, match="initial"):
        SimHal(robot, initial="lying")


def test_fault_injection_and_push(robot):
    from hexapod.hal import BusError, ImuError
    sim = SimHal(robot, terrain="flat", seed=0)
    sim.hal.servos.fail_next = 1
    with pytest.raises(BusError):
        sim.hal.servos.write_joint_targets(kin.standing_joint_angles(robot), 0.01)
    sim.hal.imu.fail_next = 1
    with pytest.raises(ImuError):
        sim.hal.imu.read()
    sim.hal.imu.read()
    x0 = sim.truth.body_position()[0]
    sim.push((15.0, 0.0, 0.0))
    sim.step_seconds(0.3)
    assert sim.truth.body_position()[0] > x0 + 0.002      # pushed to the right (+x)
    sim.push((0.0, 0.0, 0.0))
    assert not sim.truth.fallen()


@pytest.mark.parametrize("terrain", ["pitch-2/12", "pitch-4/12", "pitch-20deg", "ridge", "valley",
                                     "flashing", "rough"])
def test_every_scene_starts_standing_on_its_surface(robot, terrain):
    sim = SimHal(robot, terrain=terrain, seed=0)
    t = sim.terrain
    p = sim.truth.body_position()
    # the start is the surface point under the body, along the body's -z axis
    lift = -kin.standing_feet(robot)[:, 2].min() + robot.geometry.foot_radius
    under = p - sim.truth.body_rotation()[:, 2] * lift
    sx, sy = t.start[0], t.start[1]
    assert under == pytest.approx([sx, sy, float(t.height(sx, sy))], abs=4e-3)
    assert sim.truth.body_angles()[0] == pytest.approx(t.slope_angle(t.start[1]), abs=math.radians(1))
    assert np.all(np.abs(sim.truth.foot_clearance()) < 1e-3)
    hold_standing(sim, 3.0)
    assert not sim.truth.fallen() and sim.truth.foot_contacts().all()
    # settling into the servos' lost motion (+-0.6 deg per joint) and the contact: < 3 mm
    assert np.linalg.norm(sim.truth.body_position() - p) < 3e-3


def test_servo_speed_is_limited_by_the_no_load_speed(robot):
    sim = SimHal(robot, terrain="flat", seed=0, realism=False)
    q = kin.standing_joint_angles(robot).copy()
    q[1, 1] = math.radians(-45)      # raise the RM femur as fast as the servo can
    sim.hal.servos.write_joint_targets(q, 0.0)
    speeds = []
    for _k in range(40):
        sim.step_seconds(0.0025)
        speeds.append(abs(sim.truth.joint_velocities()[1, 1]))
    w0 = robot.servos.no_load_speed
    assert 0.7 * w0 < max(speeds) <= 1.01 * w0
    assert sim.truth.joint_positions()[1, 1] == pytest.approx(math.radians(-45), abs=math.radians(2))
    assert np.abs(sim.truth.joint_torques()).max() <= robot.servos.stall_torque + 1e-9
