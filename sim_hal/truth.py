"""Ground truth of a ``SimHal`` for metrics and tests (never given to the controller).

All positions are world frame (x right, y forward, z up), metres.
"""
import math

import numpy as np

from hexapod.firmware_py import kinematics as kin


class Truth:
    def __init__(self, sim):
        import mujoco
        self._mj = mujoco
        self._sim = sim
        m = sim.model
        legs = sim.cfg.geometry.legs
        self._foot_sites = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE,
                                                       "%s_foot" % leg.name) for leg in legs])
        foot_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "%s_foot" % leg.name)
                      for leg in legs]
        self._foot_bodies = np.array([m.geom_bodyid[g] for g in foot_geoms])
        self._geom_leg = np.full(m.ngeom, -1, int)
        for i, gid in enumerate(foot_geoms):
            self._geom_leg[gid] = i
        self._torso_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "torso_geom")
        # geoms of the robot (bodies other than world) vs terrain (world body)
        self._is_terrain = m.geom_bodyid == 0
        self._force6 = np.zeros(6)

    # ------------------------------------------------------------------ body
    def body_position(self) -> np.ndarray:
        """(3,) origin of the body frame {c}, world, m."""
        s = self._sim
        return s.data.xpos[s._torso].copy()

    def body_rotation(self) -> np.ndarray:
        """(3, 3) body -> world."""
        s = self._sim
        return s.data.xmat[s._torso].reshape(3, 3).copy()

    def body_angles(self) -> np.ndarray:
        """(rx, ry, rz) per ``kinematics.angles_xyz``: pitch = rx (nose up +), roll = ry."""
        return kin.angles_xyz(self.body_rotation())

    def body_velocity(self) -> np.ndarray:
        """(3,) linear velocity of the body origin, world, m/s."""
        s = self._sim
        return s.data.qvel[0:3].copy()

    def imu_orientation(self) -> np.ndarray:
        """(3, 3) the model's framequat sensor at the IMU site, as body -> world."""
        s = self._sim
        q = s.data.sensordata[s._s_quat:s._s_quat + 4]
        r = np.empty(9)
        self._mj.mju_quat2Mat(r, q)
        return r.reshape(3, 3)

    def cog(self) -> np.ndarray:
        """(3,) whole-robot centre of mass, world, m."""
        s = self._sim
        return s.data.subtree_com[s._torso].copy()

    # ------------------------------------------------------------------ legs
    def foot_positions(self) -> np.ndarray:
        """(6, 3) foot sphere centres, world, m."""
        return self._sim.data.site_xpos[self._foot_sites].copy()

    def foot_frames(self):
        """((6, 3), (6, 3, 3)): origin and rotation (body -> world) of the body each foot
        sphere is fixed to (the tibia), to follow a material point of the foot."""
        d = self._sim.data
        b = self._foot_bodies
        return d.xpos[b].copy(), d.xmat[b].reshape(-1, 3, 3).copy()

    def foot_contact_points(self) -> np.ndarray:
        """(6, 3) the point of each foot sphere nearest the surface below it (centre minus
        the foot radius along the terrain normal), world, m."""
        s = self._sim
        f = self.foot_positions()
        n = np.array([s.terrain.normal(x, y) for x, y in f[:, :2]])
        return f - s.cfg.geometry.foot_radius * n

    def foot_touch(self) -> np.ndarray:
        """(6,) touch sensor readings (normal force sums), N."""
        s = self._sim
        return s.data.sensordata[s._s_touch].copy()

    def foot_contacts(self) -> np.ndarray:
        """(6,) bool: the foot touches something with more than the contact threshold."""
        return self.foot_touch() > self._sim.params.contact_threshold

    def foot_clearance(self) -> np.ndarray:
        """(6,) gap between each foot sphere and the surface under it, m (about 0 in contact).

        Measured along the local surface normal from the analytic terrain
        (bumps and steps: the vertical gap times the cosine of the slope).
        Steadier than the touch sensors for a foot that carries almost no load.
        """
        s = self._sim
        f = self.foot_positions()
        z = s.terrain.height(f[:, 0], f[:, 1])
        cos = np.array([s.terrain.normal(x, y)[2] for x, y in f[:, :2]])
        return (f[:, 2] - z) * cos - s.cfg.geometry.foot_radius

    def foot_forces(self) -> np.ndarray:
        """(6, 3) total contact force the environment exerts on each foot, world, N."""
        mj = self._mj
        s = self._sim
        m, d = s.model, s.data
        out = np.zeros((6, 3))
        f6 = self._force6
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = c.geom1, c.geom2
            leg1, leg2 = self._geom_leg[g1], self._geom_leg[g2]
            if leg1 < 0 and leg2 < 0:
                continue
            mj.mj_contactForce(m, d, i, f6)
            fw = c.frame.reshape(3, 3).T @ f6[:3]     # force of geom1 on geom2, world
            if leg2 >= 0:
                out[leg2] += fw
            if leg1 >= 0:
                out[leg1] -= fw
        return out

    def joint_positions(self) -> np.ndarray:
        """(6, 3) joint (servo output) angles, rad: the motor side plus the lost motion."""
        return self._sim.output_angles().reshape(6, 3)

    def joint_velocities(self) -> np.ndarray:
        s = self._sim
        return s.data.qvel[s._vadr].reshape(6, 3).copy()

    def joint_targets(self) -> np.ndarray:
        """(6, 3) current servo set points (after latency and interpolation), rad."""
        return self._sim.data.act.reshape(6, 3).copy()

    def joint_torques(self) -> np.ndarray:
        """(6, 3) servo output torques, N m."""
        return self._sim.data.actuator_force.reshape(6, 3).copy()

    def power(self) -> float:
        """Mechanical servo power, W: sum over joints of |torque x speed|."""
        s = self._sim
        return float(np.sum(np.abs(s.data.actuator_force * s.data.qvel[s._vadr])))

    # ------------------------------------------------------------------ state
    def body_contact(self) -> bool:
        """The body box touches the terrain."""
        d = self._sim.data
        tg = self._torso_geom
        for i in range(d.ncon):
            c = d.contact[i]
            if c.geom1 == tg or c.geom2 == tg:
                return True
        return False

    def tilt(self) -> float:
        """Angle between the body z axis and the terrain normal under the body, rad."""
        p = self.body_position()
        n = self._sim.terrain.normal(p[0], p[1])
        z = self.body_rotation()[:, 2]
        return float(math.acos(max(-1.0, min(1.0, float(z @ n)))))

    def height_above_surface(self) -> float:
        p = self.body_position()
        return float(p[2] - self._sim.terrain.height(p[0], p[1]))

    def fallen(self, allow_body_contact: bool = False) -> bool:
        """Body touches the roof, tipped beyond ``fallen_tilt_deg``, or fell off / below it."""
        prm = self._sim.params
        if not allow_body_contact and self.body_contact():
            return True
        if self.tilt() > math.radians(prm.fallen_tilt_deg):
            return True
        if self.off_platform():
            return True
        return self.height_above_surface() < -prm.fallen_drop

    def off_platform(self) -> bool:
        """The body centre is no longer over the roof platform (flat: never)."""
        p = self.body_position()
        t = self._sim.terrain
        return bool(t.segments) and not bool(t._on_platform(np.asarray(p[0]), np.asarray(p[1])))

    def sample(self) -> dict:
        """A snapshot for logs / metrics (see ``metrics.summarize``)."""
        return {
            "t": float(self._sim.data.time),
            "pos": self.body_position(),
            "angles": self.body_angles(),
            "cog": self.cog(),
            "feet": self.foot_positions(),
            "contacts": self.foot_contacts(),
            "power": self.power(),
            "fallen": self.fallen(),
        }
