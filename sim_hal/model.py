"""MJCF generation: the Muto robot from ``RobotConfig`` plus a ``Terrain``.

Geometry is taken from the same config the controller uses, with the same
joint conventions as ``firmware_py.kinematics`` (a test compares MuJoCo's foot
sites with ``legs_fk``):

* body ``torso``: frame {c} (origin at the body centre in the coxa plane,
  +x right, +y forward, +z up), free joint;
* per leg, body ``<leg>_coxa`` at the hip (coxa rotation axis point), yawed by
  the leg's ``yaw``; hinge about local +z (CCW positive);
* ``<leg>_femur`` at ``coxa`` along local x; hinge about local +y (the leg's
  +y' axis): positive rotation turns +x towards -z, i.e. **lowers** the femur;
* ``<leg>_tibia`` at ``femur`` along the femur's x; hinge about local **-y**:
  positive moves the foot outwards (**opens** the knee). At zero the tibia
  points straight down (-z of the femur frame);
* ``<leg>_foot`` site and sphere at ``tibia`` down the tibia: the FK foot
  centre.

Servos: position servos (MuJoCo ``intvelocity``-style general actuator: the activation is the set
point, ctrl its rate), kp = stall torque / saturation error, force
limited to the stall torque (both rescaled with the battery voltage by SimHal);
joint damping = stall torque / no-load speed (the back-EMF line of a DC motor: at
full torque the joint cannot exceed the no-load speed), armature and friction loss
from ``cfg.sim``. Lost motion (deadband + backlash): a passive ``<joint>_play``
hinge on the same axis after each servo joint, range +-(deadband + backlash / 2).
Masses: ``mass_parts`` (servo masses on the joint axes, ``cfg.sim``). Contact:
solref / solimp from ``cfg.sim``.

Contacts: terrain geoms have ``priority=1`` so their friction (mu = 0.8 on a
roof) is used, not the max of the pair. Robot geoms never collide with each
other (contype 1 / conaffinity 0; terrain contype 0 / conaffinity 1).
"""
import math
from typing import List
from xml.sax.saxutils import quoteattr

import numpy as np

from .params import SimParams
from .terrain import Terrain

LEG_JOINTS = ("coxa", "femur", "tibia")


def _f(v) -> str:
    return " ".join("%.10g" % float(x) for x in np.atleast_1d(v))


def _quat_z(a: float) -> str:
    return _f([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])


def _quat_x(a: float) -> str:
    return _f([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])


def _rod_inertia(m: float, length: float, radius: float, axis: int) -> List[float]:
    """Diagonal inertia of a solid rod along ``axis`` about its centre."""
    ia = 0.5 * m * radius * radius
    ip = m * (3 * radius * radius + length * length) / 12.0
    out = [ip, ip, ip]
    out[axis] = ia
    return out


def joint_name(leg_name: str, j: int) -> str:
    return "%s_%s" % (leg_name, LEG_JOINTS[j])


def _combine(parts) -> tuple:
    """Mass, centre of mass and full inertia (about the CoM) of rigid parts.

    ``parts``: (mass, position (3,), inertia (3, 3) about the part's own CoM)."""
    m = sum(p[0] for p in parts)
    c = sum(p[0] * np.asarray(p[1], float) for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, pos, ii in parts:
        r = np.asarray(pos, float) - c
        inertia += np.asarray(ii, float) + mi * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return m, c, inertia


def _inertial(parts) -> str:
    m, c, i = _combine(parts)
    return ('<inertial pos="%s" mass="%.10g" fullinertia="%s"/>'
            % (_f(c), m, _f([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])))


def _point_inertia(m: float) -> np.ndarray:
    """A servo case as a 40 x 20 x 40 mm box (a point mass would be singular alone)."""
    a, b, c = 0.04, 0.02, 0.04
    return np.diag([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])


def mass_parts(cfg):
    """Per-body mass parts of the simulated robot: {'torso': [...], 'coxa': [...], ...}.

    ``sim.servo_masses_at_joints``: each servo (``sim.servo_mass``) sits on the axis of the
    joint it drives, its case on the proximal link: the coxa servos in the body at the
    hips, the femur servo at the end of the coxa, the tibia servo at the knee. The rest of
    each leg's configured mass (``mass.coxa + femur + tibia`` minus three servos) is link
    structure, a rod per link in proportion to its length. Otherwise (the old model) every
    configured link mass is a rod at the link's midpoint. ``sim.mass_scale`` scales every
    simulated mass (the controller's model, ``cfg.mass``, is not changed). Leg parts are in
    the leg's body frames; the torso's in {c} with one entry per hip."""
    g, m, s = cfg.geometry, cfg.mass, cfg.sim
    k = s.mass_scale
    bx, by, bz = (float(v) for v in m.body_size)
    ib = np.diag([m.body * (by * by + bz * bz) / 12, m.body * (bx * bx + bz * bz) / 12,
                  m.body * (bx * bx + by * by) / 12])
    torso = [(k * m.body, np.asarray(m.cog_offset, float), k * ib)]
    lengths = (g.coxa, g.femur, g.tibia)
    rod_r = (0.015, 0.015, 0.01)
    rod_axis = (0, 0, 2)
    mids = ([g.coxa / 2, 0, 0], [g.femur / 2, 0, 0], [0, 0, -g.tibia / 2])
    ends = ([g.coxa, 0, 0], [g.femur, 0, 0])
    links: List[List[tuple]] = [[], [], []]
    if s.servo_masses_at_joints:
        ms = s.servo_mass
        leg_m = m.coxa + m.femur + m.tibia
        structure = leg_m - 3 * ms
        if structure <= 0:
            raise ValueError("sim.servo_mass_kg %.3f x 3 >= the configured leg mass %.3f kg"
                             % (ms, leg_m))
        total_len = sum(lengths)
        for j in range(3):
            mj = structure * lengths[j] / total_len
            links[j].append((k * mj, mids[j], k * np.diag(
                _rod_inertia(mj, lengths[j], rod_r[j], rod_axis[j]))))
        for leg in g.legs:
            torso.append((k * ms, np.asarray(leg.hip, float), k * _point_inertia(ms)))
        links[0].append((k * ms, ends[0], k * _point_inertia(ms)))    # femur servo
        links[1].append((k * ms, ends[1], k * _point_inertia(ms)))    # tibia servo
    else:
        for j, mj in enumerate((m.coxa, m.femur, m.tibia)):
            links[j].append((k * mj, mids[j], k * np.diag(
                _rod_inertia(mj, lengths[j], rod_r[j], rod_axis[j]))))
    return {"torso": torso, "coxa": links[0], "femur": links[1], "tibia": links[2]}


def play_range(cfg) -> float:
    """Half range of a joint's lost motion (deadband + half the backlash), rad."""
    return cfg.sim.servo_deadband + 0.5 * cfg.sim.servo_backlash


def solver_name(cfg, params: SimParams) -> str:
    """``params.solver``, or by default Newton with lost motion modelled, else PGS."""
    if params.solver is not None:
        return params.solver
    return "Newton" if play_range(cfg) > 0 else "PGS"


def robot_xml(cfg, params: SimParams) -> str:
    g = cfg.geometry
    m = cfg.mass
    s = cfg.sim
    kp = cfg.servos.stall_torque / s.servo_saturation_error
    damping = cfg.servos.stall_torque / cfg.servos.no_load_speed
    tau = cfg.servos.stall_torque
    lim = np.degrees(cfg.joint_limits)                         # command (ctrl) range
    stops = lim + np.array([-1.0, 1.0]) * params.mechanical_margin_deg   # hard stops
    bx, by, bz = (float(v) for v in m.body_size)
    parts = mass_parts(cfg)
    play = math.degrees(play_range(cfg))
    # lost motion (deadband + backlash): a passive hinge on the same axis after the
    # servo's, free within +-play; the gear train's friction holds it inside the deadband
    play_fmt = ('<joint name="%%s_play" axis="%%s" range="%s" damping="0.001" armature="0.0005" '
                'frictionloss="%.10g" solreflimit="%.10g 1"/>'
                % (_f([-play, play]), s.servo_frictionloss, 2 * params.timestep)) \
        if play > 0 else ""
    r_foot = g.foot_radius
    out = []
    out.append('<body name="torso" pos="0 0 0.5">')
    out.append('<freejoint name="root"/>')
    out.append(_inertial(parts["torso"]))
    out.append('<geom name="torso_geom" type="box" size="%s" rgba="0.15 0.17 0.2 1" '
               'contype="1" conaffinity="0" mass="0"/>' % _f([bx / 2, by / 2, bz / 2]))
    out.append('<geom name="head" type="box" pos="0 %.10g 0.02" size="0.03 0.015 0.015" '
               'rgba="0.9 0.6 0.1 1" contype="0" conaffinity="0" mass="0"/>' % (by / 2))
    out.append('<site name="imu" pos="%s" size="0.01"/>' % _f(s.imu_position))
    for leg in g.legs:
        n = leg.name
        out.append('<body name="%s_coxa" pos="%s" quat="%s">' % (n, _f(leg.hip), _quat_z(leg.yaw)))
        out.append(_inertial(parts["coxa"]))
        out.append('<joint name="%s_coxa" axis="0 0 1" range="%s"/>' % (n, _f(stops[0])))
        if play_fmt:
            out.append(play_fmt % ("%s_coxa" % n, "0 0 1"))
        out.append('<geom type="capsule" fromto="0 0 0 %.10g 0 0" size="0.013" '
                   'rgba="0.2 0.2 0.22 1" contype="1" conaffinity="0" mass="0"/>' % g.coxa)
        out.append('<body name="%s_femur" pos="%.10g 0 0">' % (n, g.coxa))
        out.append(_inertial(parts["femur"]))
        out.append('<joint name="%s_femur" axis="0 1 0" range="%s"/>' % (n, _f(stops[1])))
        if play_fmt:
            out.append(play_fmt % ("%s_femur" % n, "0 1 0"))
        out.append('<geom type="capsule" fromto="0 0 0 %.10g 0 0" size="0.011" '
                   'rgba="0.75 0.75 0.78 1" contype="1" conaffinity="0" mass="0"/>' % g.femur)
        out.append('<body name="%s_tibia" pos="%.10g 0 0">' % (n, g.femur))
        out.append(_inertial(parts["tibia"]))
        out.append('<joint name="%s_tibia" axis="0 -1 0" range="%s"/>' % (n, _f(stops[2])))
        if play_fmt:
            out.append(play_fmt % ("%s_tibia" % n, "0 -1 0"))
        out.append('<geom type="capsule" fromto="0 0 0 0 0 %.10g" size="0.008" '
                   'rgba="0.2 0.45 0.8 1" contype="1" conaffinity="0" mass="0"/>'
                   % (-(g.tibia - 2 * r_foot)))
        out.append('<geom name="%s_foot" type="sphere" pos="0 0 %.10g" size="%.10g" '
                   'rgba="0.1 0.1 0.1 1" contype="1" conaffinity="0" condim="3" mass="0" '
                   'friction="0.8 0.005 0.0001"/>' % (n, -g.tibia, r_foot))
        out.append('<site name="%s_foot" pos="0 0 %.10g" size="%.10g" rgba="0 0 0 0"/>'
                   % (n, -g.tibia, r_foot + 0.003))
        out.append('</body></body></body>')
    out.append('</body>')
    body = "\n".join(out)

    act = []
    for leg in g.legs:
        for j in range(3):
            jn = joint_name(leg.name, j)
            # intvelocity-style: the activation is the servo set point (limited to the
            # command range), ctrl its rate; a move_time ramp is then one ctrl value
            # per command instead of a Python update per physics step. actearly:
            # the force uses the set point at the end of the step. Gain and force limit
            # are rescaled with the supply voltage by SimHal (battery sag).
            act.append('<general name="%s" joint="%s" dyntype="integrator" gaintype="fixed" '
                       'biastype="affine" gainprm="%.10g" biasprm="0 %.10g 0" '
                       'forcelimited="true" forcerange="%.10g %.10g" actlimited="true" '
                       'actrange="%s" actearly="true"/>'
                       % (jn, jn, kp, -kp, -tau, tau, _f(cfg.joint_limits[j])))
    sens = ['<accelerometer name="accel" site="imu"/>', '<gyro name="gyro" site="imu"/>',
            '<magnetometer name="mag" site="imu"/>', '<framequat name="orientation" '
            'objtype="site" objname="imu"/>']
    sens += ['<touch name="%s_touch" site="%s_foot"/>' % (leg.name, leg.name) for leg in g.legs]
    defaults = ('<default><joint damping="%.10g" armature="%.10g" frictionloss="%.10g" '
                'limited="true"/>'
                '<geom solref="%.10g %.10g" solimp="%s"/></default>'
                % (damping, s.servo_armature, s.servo_frictionloss, s.contact_timeconst,
                   s.contact_dampratio, _f(s.contact_solimp)))
    return body, "\n".join(act), "\n".join(sens), defaults


def terrain_xml(terrain: Terrain) -> str:
    mu = terrain.friction
    fr = 'friction="%.10g 0.005 0.0001" priority="1" contype="0" conaffinity="1"' % mu
    out = []
    if terrain.infinite_floor:
        out.append('<geom name="floor" type="plane" size="0 0 0.05" pos="0 0 %.10g" '
                   'material="grid" %s/>' % (terrain.floor_z, fr))
    else:
        out.append('<geom name="floor" type="plane" size="0 0 0.05" pos="0 0 %.10g" '
                   'material="grid" %s/>' % (terrain.floor_z, fr))
        for box in terrain.boxes + [b for b, _, _ in terrain.bumps]:
            out.append('<geom name=%s type="box" pos="%s" size="%s" quat="%s" rgba="%s" %s/>'
                       % (quoteattr(box.name), _f(box.pos), _f(box.half),
                          _quat_x(box.angle_x) if box.quat is None else _f(box.quat),
                          _f(box.rgba), fr))
    return "\n".join(out)


def build_xml(cfg, terrain: Terrain, params: SimParams) -> str:
    body, act, sens, defaults = robot_xml(cfg, params)
    return """<mujoco model="%(name)s">
<compiler angle="degree" autolimits="true"/>
<option timestep="%(dt).10g" integrator="%(integ)s" solver="%(solver)s" cone="%(cone)s" impratio="%(imp).10g"
        noslip_iterations="%(noslip)d" iterations="%(it)d" ls_iterations="%(ls)d" tolerance="%(tol).10g" ls_tolerance="%(lstol).10g" magnetic="%(mag)s"/>
<visual><global offwidth="1280" offheight="720"/><quality shadowsize="2048"/>
<headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/></visual>
<asset>
<texture name="grid" type="2d" builtin="checker" rgb1="0.42 0.45 0.5" rgb2="0.32 0.35 0.4"
         width="256" height="256"/>
<material name="grid" texture="grid" texrepeat="8 8" texuniform="true"/>
<texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.95 0.95 1"
         width="64" height="64"/>
</asset>
%(defaults)s
<worldbody>
<light name="sun" pos="1 -1 4" dir="-0.2 0.3 -1" directional="true" diffuse="0.6 0.6 0.6"/>
%(terrain)s
%(body)s
</worldbody>
<actuator>
%(act)s
</actuator>
<sensor>
%(sens)s
</sensor>
</mujoco>
""" % dict(name=cfg.name, dt=params.timestep, solver=solver_name(cfg, params), integ=params.integrator, cone=params.cone,
           imp=params.impratio, noslip=cfg.sim.contact_noslip_iterations,
           it=params.solver_iterations, tol=params.tolerance, lstol=params.ls_tolerance, ls=params.ls_iterations,
           mag=_f(params.magnetic_field_ut), defaults=defaults, terrain=terrain_xml(terrain),
           body=body, act=act, sens=sens)


def build_model(cfg, terrain: Terrain, params: SimParams):
    import mujoco
    return mujoco.MjModel.from_xml_string(build_xml(cfg, terrain, params))
