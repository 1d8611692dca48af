"""The physics of one scenario: a MuJoCo model and data with named accessors and ground truth.

The world frame is the arm frame (SCARA base on joint 1's axis, z up, metres). ``World.step``
is the only place physics advances: before each MuJoCo step it runs the registered controllers
(the simulated arm and gripper) and the scenario's disturbances (wind impulses, a shaking
platform). Ground truth is read from the simulator, never from the robot's belief.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np

from strawpick.config import check_range
from strawpick.runtime.control.kinematics import ScaraConfig
from strawpick.sim_eval.mjcf import PhysicsConfig, berry_vertices, build_xml
from strawpick.sim_eval.plant import plant_dynamics
from strawpick.sim_eval.rig import CameraConfig, GripperConfig
from strawpick.sim_eval.scenario import Scenario
from strawpick.types import Berry3D, Box3D

Hook = Callable[["World"], None]
HOME_Q = (0.6435, 2.4981, 0.05)  # tip at (0, 0.15, 0.05): under the camera, clear of the row


@dataclass(frozen=True)
class WorldConfig:
    """The rig and physics around a scenario. settle_s: physics run before time 0 so the
    berries hang at rest; home_q: (3,) arm joints at reset. extra_cameras: the robot's other
    cameras (MJCF ``d435_2``, ...; none by default)."""

    scara: ScaraConfig = field(default_factory=ScaraConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    settle_s: float = 1.5
    home_q: tuple[float, float, float] = HOME_Q
    extra_cameras: tuple[CameraConfig, ...] = ()

    def __post_init__(self) -> None:
        check_range(self)
        if not 0.0 <= self.settle_s <= 60.0:
            raise ValueError(f"WorldConfig.settle_s: expected 0..60 s, got {self.settle_s}")


class World:
    """MuJoCo model + data for ``scenario`` with named, ground-truth accessors."""

    def __init__(
        self,
        scenario: Scenario,
        cfg: WorldConfig | None = None,
        xml_filter: Callable[[str], str] | None = None,
    ) -> None:
        """``xml_filter`` rewrites the built MJCF before it is loaded (e.g. to add a
        calibration board, :mod:`strawpick.sim_eval.calib_board`); the names above must stay."""
        self.scenario = scenario
        self.cfg = cfg or WorldConfig()
        c = self.cfg
        self.xml = build_xml(scenario, c.scara, c.gripper, c.camera, c.physics, c.extra_cameras)
        if xml_filter is not None:
            self.xml = xml_filter(self.xml)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self.hooks: list[Hook] = []
        dist = scenario.disturbances
        self._disturbed = bool(dist.wind) or dist.shake_amplitude > 0
        m = self.model
        self.berry_ids = tuple(b.id for b in scenario.berries)
        self._body = {b: m.body(f"berry{b}").id for b in self.berry_ids}
        self._fruit = {b: m.geom(f"berry{b}_fruit").id for b in self.berry_ids}
        self._eq = {b: m.equality(f"cut{b}").id for b in self.berry_ids}
        self._free_dof = {b: int(m.jnt_dofadr[m.joint(f"berry{b}").id]) for b in self.berry_ids}
        self._verts = {b.id: berry_vertices(b) for b in scenario.berries}
        self._ped = {b.id: [m.body(f"ped{b.id}_0").id] for b in scenario.berries}
        self._ped_geom = {m.geom(f"ped{b.id}_0").id: b.id for b in scenario.berries}
        self._set_plant_dynamics()
        self._geom_berry = {g: b for b, g in self._fruit.items()}
        self.arm_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in ("theta1", "theta2", "z")])
        self.arm_dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in ("theta1", "theta2", "z")])
        self.arm_act = np.array([m.actuator(f"a_{n}").id for n in ("theta1", "theta2", "z")])
        nf = c.gripper.n_fingers
        self.finger_qpos = np.array([m.jnt_qposadr[m.joint(f"finger{k}").id] for k in range(nf)])
        self.finger_act = np.array([m.actuator(f"a_finger{k}").id for k in range(nf)])
        self._finger_body = [m.body(f"finger{k}").id for k in range(nf)]
        self._finger_geom = [m.geom(f"finger{k}").id for k in range(nf)]
        self._tip = m.site("tip").id
        self._gripper_body = m.body("gripper").id
        self._gripper_geoms = {
            g for g in range(m.ngeom) if self._is_gripper_body(int(m.geom_bodyid[g]))
        }
        self._ped_capsule = {b: m.geom(f"ped{b}_0").id for b in self.berry_ids}
        self._init_step_buffers()
        self.reset()

    def _init_step_buffers(self) -> None:
        """Views into ``data`` and scratch arrays that the per-step work writes in place (a
        numpy call that allocates costs as much as the arithmetic it does), and the wind's
        gusts as the rows they push and the times at which the set of blowing gusts changes."""
        d, n = self.data, len(self.berry_ids)
        self._xpos = d.xpos
        self._calyx_vel = d.qvel[self._swing_dofs].reshape(n, 6)[:, :3]
        self._calyx_frc = d.qfrc_applied[self._swing_dofs].reshape(n, 6)[:, :3]
        self._node_prev = np.zeros((n, 3))
        self._node_now = np.zeros((n, 3))
        self._swing_c_now = -self._swing_c
        self._swing_c_col = self._swing_c_now[:, None]
        dist = self.scenario.disturbances
        bodies = sorted({self._body[berry] for _, berry, _, _ in dist.wind})
        self._wind_rows = np.array(bodies, dtype=np.int64)
        self._wind_row = {body: i for i, body in enumerate(bodies)}
        self._wind_force = np.zeros((len(bodies), 3))
        self._wind_bounds = sorted(
            {start for start, _, _, _ in dist.wind}
            | {start + duration for start, _, _, duration in dist.wind}
        )
        self._wind_span = (np.inf, -np.inf)  # [lo, hi): no time yet
        self._shake_omega = 2 * np.pi * dist.shake_hz

    def _set_plant_dynamics(self) -> None:
        """Rest angles and damping of every stem and pedicel hinge from the built model's
        masses and inertias (:func:`strawpick.sim_eval.plant.plant_dynamics`)."""
        m, scn = self.model, self.scenario
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        berry_of_ped = {self._ped[b.id][0]: self._body[b.id] for b in scn.berries}
        children: dict[int, list[int]] = {}
        for body in range(1, m.nbody):
            children.setdefault(int(m.body_parentid[body]), []).append(body)

        def carried(body: int) -> list[int]:
            out, todo = [], [body]
            while todo:
                b = todo.pop()
                out.append(b)
                todo += children.get(b, [])
                if b in berry_of_ped:
                    out.append(berry_of_ped[b])
            return out

        zeta_truss = {
            t.id: float(np.mean([b.damping_ratio for b in scn.berries if b.truss == t.id]))
            for t in scn.trusses
        }
        zetas, hinges = {}, {}
        self._stem_joints: dict[int, list[int]] = {t.id: [] for t in scn.trusses}
        for jnt in range(m.njnt):
            name = m.joint(jnt).name
            if name.startswith("ped"):
                zetas[jnt] = scn.berry(int(name[3:].split("_")[0])).damping_ratio
            elif name.startswith("truss"):
                zetas[jnt] = zeta_truss[int(name[5:].split("_")[0])]
                self._stem_joints[int(name[5:].split("_")[0])].append(jnt)
            else:
                continue
            hinges[jnt] = carried(int(m.jnt_bodyid[jnt]))
        damping = plant_dynamics(m, d, zetas, hinges)
        for jnt, c in damping.items():
            if m.joint(jnt).name.startswith("truss"):
                m.dof_damping[m.jnt_dofadr[jnt]] = c
        # a berry's swing is damped by a torque on the fruit against its node's rotation: the
        # fruit carries the inertia (its pedicel, welded to it, is nearly massless)
        ids = self.berry_ids
        self._swing_c = np.array([damping[m.joint(f"ped{b}_0").id] for b in ids])
        self._swing_body = np.array([self._body[b] for b in ids])
        first = self._free_dof[ids[0]]
        if [self._free_dof[b] for b in ids] != list(range(first, first + 6 * len(ids), 6)):
            raise ValueError("World: the berries' free joints must be consecutive (mjcf._berries)")
        self._swing_dofs = slice(first, first + 6 * len(ids))  # views, cheaper than indexing
        lever = np.array([scn.berry(b).peduncle_length for b in ids])
        self._swing_c = self._swing_c / lever**2  # hinge damping -> at the calyx [N s/m]
        self._swing_node = np.array(
            [m.body(f"node{scn.berry(b).truss}").id for b in ids], dtype=np.int64
        )
        self._plant0 = {
            name: getattr(m, name).copy()
            for name in (
                "qpos_spring",
                "dof_damping",
                "jnt_stiffness",
                "dof_armature",
                "geom_contype",
                "geom_conaffinity",
            )
        }

    # --- time and stepping ------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulation time [s] since the end of settling."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self) -> None:
        """Home the arm, close the fingers, let the plants settle, then start the clock at 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for name, values in self._plant0.items():  # undo what cut() changed in the model
            getattr(m, name)[:] = values
        self._swing_c_now[:] = -self._swing_c  # in place: _swing_c_col views it
        self._wind_span = (np.inf, -np.inf)
        d.qpos[self.arm_qpos] = self.cfg.home_q
        d.ctrl[self.arm_act] = self.cfg.home_q
        closed = self.cfg.gripper.tilt(self.cfg.gripper.closed_radius)
        d.qpos[self.finger_qpos] = closed
        d.ctrl[self.finger_act] = closed
        mujoco.mj_forward(m, d)
        np.take(d.xpos, self._swing_node, axis=0, out=self._node_prev, mode="clip")
        k = -1.0 / self.timestep
        for _ in range(int(round(self.cfg.settle_s / self.timestep))):
            self._damp_swings(k)
            mujoco.mj_step(m, d)
        d.time = 0.0
        for b in self.scenario.berries:
            if any(b.swing):
                d.qvel[self._free_dof[b.id] : self._free_dof[b.id] + 3] = b.swing
        mujoco.mj_forward(m, d)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, running controllers and disturbances before each."""
        m, d, hooks, mj_step = self.model, self.data, self.hooks, mujoco.mj_step
        damp, disturb = self._damp_swings, self._disturb if self._disturbed else None
        k = -1.0 / self.timestep
        for _ in range(n):
            for hook in hooks:
                hook(self)
            if disturb is not None:
                disturb()
            damp(k)
            mj_step(m, d)

    def run(self, seconds: float) -> None:
        self.step(max(0, int(round(seconds / self.timestep))))

    def _damp_swings(self, k: float) -> None:
        """A force -c / l^2 (v_calyx - v_node) on every attached berry's calyx (a cut berry's
        c is 0): the hinge damping c of its swing about the node, applied where the berry's
        mass is (a torque on the fruit alone would act on its tiny inertia about its own
        centre). The node's velocity is its last step's, (x_now - x_prev) / dt with
        ``k`` = -1 / dt; the reaction on the node is left out (the node's damping is its stem's
        joints'). Every operation writes into a buffer or a view of ``data``."""
        now, rel = self._node_now, self._node_prev
        self._xpos.take(self._swing_node, 0, now, "clip")  # the method: np.take wraps it
        np.subtract(now, rel, out=rel)
        rel *= k
        rel += self._calyx_vel  # calyx velocity relative to the node
        np.multiply(self._swing_c_col, rel, out=self._calyx_frc)
        self._node_prev, self._node_now = now, rel

    def _disturb(self) -> None:
        """The wind's forces on the berries it blows on (the gusts blowing now, summed in their
        order; recomputed only when ``time`` leaves the span over which that set holds) and the
        platform's shake."""
        dist, d, t = self.scenario.disturbances, self.data, self.time
        if dist.wind:
            lo, hi = self._wind_span
            if not lo <= t < hi:
                self._wind_blowing(t)
            d.xfrc_applied[self._wind_rows, :3] = self._wind_force
        if dist.shake_amplitude > 0:
            d.mocap_pos[0, 0] = dist.shake_amplitude * np.sin(self._shake_omega * t)

    def _wind_blowing(self, t: float) -> None:
        """The summed force of the gusts blowing at ``t`` on each pushed berry, and the span
        [lo, hi) between the gusts' neighbouring start and end times, over which the set of
        blowing gusts is the same as at ``t``."""
        force = self._wind_force
        force[:] = 0.0
        for start, berry, f, duration in self.scenario.disturbances.wind:
            if start <= t < start + duration:
                force[self._wind_row[self._body[berry]]] += f
        bounds = self._wind_bounds
        i = bisect.bisect_right(bounds, t)
        lo = bounds[i - 1] if i else -np.inf
        self._wind_span = (lo, bounds[i] if i < len(bounds) else np.inf)

    # --- berries ----------------------------------------------------------------------------

    def berry_pose(self, berry: int) -> tuple[np.ndarray, np.ndarray]:
        """(3,) calyx position and (4,) wxyz orientation of ``berry``, arm frame."""
        b = self._body[berry]
        return self.data.xpos[b].copy(), self.data.xquat[b].copy()

    def berry_vertices(self, berry: int) -> np.ndarray:
        """(M, 3) the berry's mesh vertices in the arm frame, metres."""
        b = self._body[berry]
        return self._verts[berry] @ self.data.xmat[b].reshape(3, 3).T + self.data.xpos[b]

    def berry_box(self, berry: int) -> Box3D:
        """The berry's axis-aligned 3D box in the arm frame (its true extent)."""
        return Box3D(*self._extent(berry))

    def _extent(self, berry: int) -> tuple[np.ndarray, np.ndarray]:
        """(3,) centre and (3,) size of :meth:`berry_box`, without building the box."""
        v = self.berry_vertices(berry)
        lo, hi = v.min(axis=0), v.max(axis=0)
        return (lo + hi) / 2, hi - lo

    def berry_center(self, berry: int) -> np.ndarray:
        return self.berry_box(berry).center

    def berry_class(self, berry: int) -> str:
        return self.scenario.berry(berry).cls

    def truss_of(self, berry: int) -> int:
        return self.scenario.berry(berry).truss

    def is_cut(self, berry: int) -> bool:
        return not bool(self.data.eq_active[self._eq[berry]])

    def cut(self, berry: int) -> None:
        """Detach ``berry`` from its pedicel (the cutter switches its weld off).

        The stub left on the plant stops colliding (the cutter's blade removes the pedicel
        between the fingers) and keeps the angle it had: its springs, pre-loaded to carry the
        berry, would otherwise fling the nearly massless capsule. The stem's pre-load drops by
        the berry's weight, so the truss stays where it is: how far a real truss rises when a
        berry is picked depends on a stiffness nobody has measured, and the linear springs
        would overstate it (they hold the berry's whole weight over radians).
        """
        m, d = self.model, self.data
        body = self._body[berry]
        weight = float(m.body_mass[body]) * np.array([0.0, 0.0, -9.81])
        for jnt in self._stem_joints[self.scenario.berry(berry).truss]:
            r = d.xipos[body] - d.xanchor[jnt]
            tau = float(d.xaxis[jnt] @ np.cross(r, weight))
            m.qpos_spring[m.jnt_qposadr[jnt]] += tau / float(m.jnt_stiffness[jnt])
        d.eq_active[self._eq[berry]] = 0
        self._swing_c_now[self.berry_ids.index(berry)] = 0.0
        geom = m.geom(f"ped{berry}_0").id
        m.geom_contype[geom] = m.geom_conaffinity[geom] = 0
        for name in (f"ped{berry}_0", f"ped{berry}_0_y"):
            jnt = m.joint(name).id
            m.qpos_spring[m.jnt_qposadr[jnt]] = d.qpos[m.jnt_qposadr[jnt]]
            m.dof_damping[m.jnt_dofadr[jnt]] = 2 * float(np.sqrt(m.jnt_stiffness[jnt] * 1e-7))

    def berry_speed(self, berry: int) -> float:
        dof = self._free_dof[berry]
        return float(np.linalg.norm(self.data.qvel[dof : dof + 3]))

    def contacts(self, berry: int) -> set[str]:
        """Names of what touches the berry's fruit now: ``berry{j}``, ``gripper``, ``floor``."""
        d, m, fruit = self.data, self.model, self._fruit[berry]
        out: set[str] = set()
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            if fruit not in (g1, g2):
                continue
            other = g2 if g1 == fruit else g1
            if other in self._geom_berry:
                out.add(f"berry{self._geom_berry[other]}")
            elif other in self._gripper_geoms:
                out.add("gripper")
            else:
                out.add(m.geom(other).name or f"geom{other}")
        return out

    def clamped_pedicels(self) -> set[int]:
        """Berries whose pedicel is caught between the fingers now: the pedicel's capsule
        touches a gripper geom and passes through the space the fingers enclose
        (:meth:`enclosed`, sampled every millimetre along the capsule). A pedicel leaning on a
        finger's outer surface is not counted: with the fingers closed their cone lies wholly
        within the hinge circle, so a test on the contact's distance to the axis alone would
        take such a contact for a pinch."""
        d, m = self.data, self.model
        touching: set[int] = set()
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            for ped, other in ((g1, g2), (g2, g1)):
                if ped in self._ped_geom and other in self._gripper_geoms:
                    touching.add(ped)
        out: set[int] = set()
        for ped in touching:
            centre, axis = d.geom_xpos[ped], d.geom_xmat[ped].reshape(3, 3)[:, 2]
            half = float(m.geom_size[ped][1])
            for s in np.linspace(-half, half, max(2, int(2 * half / 0.001) + 1)):
                if self.enclosed(centre + s * axis):
                    out.add(self._ped_geom[ped])
                    break
        return out

    def enclosed(self, point: np.ndarray) -> bool:
        """``point`` (3,) lies between the fingers: above the cutter plane, below the finger
        tops, inside the polygon the fingers' centre lines bound at its height (a point on a
        finger's inner surface is inside it, one on its outer surface outside)."""
        m, d = self.model, self.data
        p = np.asarray(point, dtype=float)
        verts = []
        for body, geom in zip(self._finger_body, self._finger_geom, strict=True):
            hinge = d.xpos[body]
            length = 2 * float(m.geom_size[geom][1])
            axis = (d.geom_xpos[geom] - hinge) / (length / 2)  # hinge -> top, unit
            if axis[2] <= 1e-6:
                return False
            s = (p[2] - hinge[2]) / axis[2]
            if not 0.0 <= s <= length:
                return False
            verts.append((hinge + s * axis)[:2])
        v = np.array(verts)
        edges = np.roll(v, -1, axis=0) - v

        def side(q: np.ndarray) -> np.ndarray:
            r = q - v
            return np.asarray(edges[:, 0] * r[:, 1] - edges[:, 1] * r[:, 0])

        return bool(np.all(side(p[:2]) * side(v.mean(axis=0)) > 0))

    def in_gripper(self, berry: int) -> bool:
        """The berry's centre is held by the closed gripper: in the cavity (below the cutter
        plane, within the cavity's radius, above its floor) or between the fingers
        (:meth:`enclosed`). A berry resting against the closed fingers' outside is not."""
        g, tip = self.cfg.gripper, self.tip()
        c = self.berry_center(berry)
        depth = float(tip[2] + g.cutter_z - c[2])  # below the cutter plane
        in_cavity = 0.0 < depth < g.cavity_depth and bool(
            np.hypot(*(c[:2] - tip[:2])) < g.cavity_radius
        )
        return in_cavity or self.enclosed(c)

    def oracle_berries(self) -> list[Berry3D]:
        """Every berry still on the plant as a :class:`Berry3D`, track_id = berry id."""
        return [
            Berry3D(self.berry_box(b), self.berry_class(b), 1.0, b)
            for b in self.berry_ids
            if not self.is_cut(b)
        ]

    # --- gripper geometry -------------------------------------------------------------------

    def _is_gripper_body(self, body: int) -> bool:
        while body > 0:
            if body == self._gripper_body:
                return True
            body = int(self.model.body_parentid[body])
        return False

    def tip(self) -> np.ndarray:
        """(3,) gripper tip (ring centre at the r_gri opening), arm frame."""
        return self.data.site_xpos[self._tip].copy()

    def arm_q(self) -> np.ndarray:
        return self.data.qpos[self.arm_qpos].copy()

    def ring_radius(self) -> float:
        """Current finger-top radius [m]."""
        return self.cfg.gripper.radius(float(np.mean(self.data.qpos[self.finger_qpos])))

    def _axis_offset(self, berry: int) -> tuple[float, np.ndarray]:
        """Horizontal distance of the berry's centre to the gripper axis, and its box."""
        box = self.berry_box(berry)
        return float(np.hypot(*(box.center[:2] - self.tip()[:2]))), box.center

    def in_ring(self, berry: int) -> bool:
        """The berry crosses the ring plane inside the ring radius."""
        dist, _ = self._axis_offset(berry)
        box, z = self.berry_box(berry), self.tip()[2]
        return dist < max(self.ring_radius(), 1e-3) and box.bottom_z < z < box.top_z

    def in_cavity(self, berry: int) -> bool:
        """The lower IR beam (``sensor_margin`` below the cutter plane) sees the berry."""
        g = self.cfg.gripper
        dist, _ = self._axis_offset(berry)
        beam = self.tip()[2] + g.cutter_z - g.sensor_margin
        return dist < g.cavity_radius and self.berry_box(berry).bottom_z < beam

    def passed_cutter(self, berry: int) -> bool:
        """The whole fruit is below the cutter plane, inside the cavity (peduncle cuttable)."""
        g = self.cfg.gripper
        dist, _ = self._axis_offset(berry)
        calyx_z = self.berry_pose(berry)[0][2]
        return dist < g.cavity_radius and calyx_z < self.tip()[2] + g.cutter_z - 0.002

    def cavity_sensors(self) -> tuple[bool, bool]:
        """(berry_inside, passed_cutter): whether any berry is :meth:`in_cavity`, and whether
        any has :meth:`passed_cutter` (the gripper's two IR sensors), each berry's extent
        computed once for both."""
        g, tip = self.cfg.gripper, self.tip()
        beam = tip[2] + g.cutter_z - g.sensor_margin
        cutter = tip[2] + g.cutter_z - 0.002
        inside = passed = False
        for b in self.berry_ids:
            centre, size = self._extent(b)
            if not float(np.hypot(*(centre[:2] - tip[:2]))) < g.cavity_radius:
                continue
            inside = inside or float(centre[2] - size[2] / 2) < beam
            passed = passed or bool(self.data.xpos[self._body[b], 2] < cutter)
            if inside and passed:
                break
        return inside, passed

    def peduncle_crossing(self, berry: int) -> float | None:
        """Horizontal distance [m] from the axis where the berry's peduncle crosses the cutter
        plane, or None when it does not cross it."""
        z_cut = self.tip()[2] + self.cfg.gripper.cutter_z
        pts = self._peduncle_points(berry)
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            if (a[2] - z_cut) * (b[2] - z_cut) <= 0 and a[2] != b[2]:
                p = a + (z_cut - a[2]) / (b[2] - a[2]) * (b - a)
                return float(np.hypot(*(p[:2] - self.tip()[:2])))
        return None

    def _peduncle_points(self, berry: int) -> np.ndarray:
        """(3, 3) the peduncle as a polyline from the truss down to the calyx: the pedicel
        capsule's node end, its other end, then the calyx. The capsule is what collides; the
        weld that holds the berry on it is soft, so the calyx can hang off the capsule's end
        (by 19 mm where a cavity rim holds the capsule back), and the straight chord node ->
        calyx would then pass through the gripper's wall where no peduncle is."""
        m, d = self.model, self.data
        geom = self._ped_capsule[berry]
        centre, axis = d.geom_xpos[geom], d.geom_xmat[geom].reshape(3, 3)[:, 2]
        half = float(m.geom_size[geom][1])
        ends = [centre - half * axis, centre + half * axis]
        node = d.xpos[self._ped[berry][0]]
        ends.sort(key=lambda e: float(np.linalg.norm(e - node)))
        return np.array([ends[0], ends[1], self.berry_pose(berry)[0]])
