"""Scenario -> MJCF: the tunnel, table row, trusses, pedicels, berries, SCARA arm, gripper, D435.

Names the rest of the package relies on (see :mod:`strawpick.sim_eval.world`):
``berry{i}`` (free body, origin at the calyx), ``berry{i}_fruit``, ``ped{i}_0`` (the pedicel:
one capsule from the truss's branch node to the calyx, two bending hinges ``ped{i}_0`` and
``ped{i}_0_y`` at the node), ``cut{i}`` (the weld that holds berry i on its pedicel; the cutter
switches it off), ``truss{j}``, ``truss{j}_{k}`` (the stem's segments from the crown, hinged at
their tops like the pedicels), ``node{j}`` (the branch node), ``row`` (mocap body carrying the
table and plants, moved to shake the platform), joints ``theta1 theta2 z``, fingers
``finger{k}``, site ``tip``, camera ``d435`` (and ``d435_2``, ... with more cameras), lights
``led`` and ``tunnel``.

Collision groups (contype / conaffinity): berries 2/2 (berry-berry, berry-gripper, berry-floor,
berry-stem), pedicels and stems 4/2 (berries and gripper; a berry never touches its own
pedicel), gripper 8/6, floor 1/2; leaves, table and arm links do not collide. The physics is
tuned for speed: 4 ms steps, implicitfast, Newton with few iterations.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strawpick.config import check_range
from strawpick.runtime.control.kinematics import ScaraConfig
from strawpick.sim_eval.plant import PLANT, stem_points
from strawpick.sim_eval.rig import CameraConfig, GripperConfig
from strawpick.sim_eval.scenario import BerrySpec, Scenario, kelvin_to_rgb

BERRY = 'contype="2" conaffinity="2"'
STEM = 'contype="4" conaffinity="2"'
GRIP = 'contype="8" conaffinity="6"'
VISUAL = 'contype="0" conaffinity="0"'


@dataclass(frozen=True)
class PhysicsConfig:
    """Plant geometry and solver settings (SI). The plant's joint stiffness, rest shape and
    damping are not set here: :func:`strawpick.sim_eval.plant.plant_dynamics` derives them from
    the built model's masses and inertias and each berry's damping ratio.

    stem_segments: capsules from the crown to the branch node, each hinged at its top;
    stem_radius / pedicel_radius: capsule radii (:data:`plant.STEM_DIAMETER`,
    :data:`plant.PEDICEL_DIAMETER`).
    """

    timestep: float = 0.004
    stem_segments: int = 3
    stem_radius: float = PLANT.stem_diameter / 2
    pedicel_radius: float = PLANT.pedicel_diameter / 2

    def __post_init__(self) -> None:
        check_range(self)
        if not 1 <= self.stem_segments <= 10 or self.timestep <= 0:
            raise ValueError(
                f"PhysicsConfig: stem_segments {self.stem_segments} must be 1..10 and timestep "
                f"{self.timestep} positive"
            )


def _f(values: np.ndarray | tuple | list) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def berry_vertices(berry: BerrySpec, rings: int = 10, around: int = 16) -> np.ndarray:
    """(M, 3) convex strawberry-shaped vertices in the berry frame (origin at the calyx, the
    fruit along -z to its tip at z = -length), metres. ``shape`` blends ellipsoid (0) and cone."""
    r_max, c = berry.width / 2, berry.shape
    pts = [(0.0, 0.0, -berry.length)]
    angles = np.linspace(0, 2 * np.pi, around, endpoint=False)
    for s in np.linspace(0, 1, rings + 2)[1:-1]:
        if s <= 0.8:
            u = s / 0.8
            r = r_max * ((1 - c) * np.sqrt(u * (2 - u)) + c * u)
        else:
            u = (s - 0.8) / 0.2
            r = r_max * np.sqrt(1 - 0.7 * u * u)
        z = -berry.length * (1 - s)
        pts += [(r * np.cos(a), r * np.sin(a), z) for a in angles]
    top_r = r_max * np.sqrt(0.3)
    pts += [(top_r * np.cos(a), top_r * np.sin(a), 0.0) for a in angles]
    return np.array(pts)


def _berry_assets(scn: Scenario) -> list[str]:
    out = []
    for b in scn.berries:
        out.append(f'<mesh name="berry{b.id}" vertex="{_f(berry_vertices(b).ravel())}"/>')
        out.append(
            f'<material name="berry{b.id}" rgba="{_f(b.rgba)}" specular="0.6" shininess="0.6"/>'
        )
    return out


def _hinges(name: str, diameter: float, length: float) -> str:
    """Two bending hinges (about x, then y; no twist, which a hanging plant does not need) with
    the stiffness E I / l of a rod of ``diameter`` and ``length``. Rest angle and damping are
    set on the compiled model (:func:`strawpick.sim_eval.plant.plant_dynamics`)."""
    k = f'stiffness="{PLANT.bending_stiffness(diameter, length):.6g}" armature="1e-7"'
    return (
        f'<joint name="{name}" type="hinge" axis="1 0 0" {k}/>'
        f'<joint name="{name}_y" type="hinge" axis="0 1 0" {k}/>'
    )


def _pedicel(b: BerrySpec, node: np.ndarray, phys: PhysicsConfig) -> str:
    """Berry b's pedicel: one capsule from the branch node to its calyx, hinged at the node."""
    calyx = np.array(b.top) - node
    return (
        f'<body name="ped{b.id}_0" pos="0 0 0">'
        f"{_hinges(f'ped{b.id}_0', PLANT.pedicel_diameter, float(np.linalg.norm(calyx)))}"
        f'<geom name="ped{b.id}_0" type="capsule" size="{phys.pedicel_radius:.5g}" '
        f'fromto="0 0 0 {_f(calyx)}" rgba="0.35 0.55 0.2 1" density="{PLANT.tissue_density}" '
        f"{STEM}/></body>"
    )


def _trusses(scn: Scenario, phys: PhysicsConfig) -> list[str]:
    """Each truss a tree: ``stem_segments`` capsules from the crown (``anchor``) along
    :func:`plant.stem_points` to the branch node, nested bodies ``truss{j}_{k}`` hinged at their
    tops, and every berry's pedicel hinged at the node."""
    out = []
    for t in scn.trusses:
        pts = stem_points(np.array(t.anchor), np.array(t.node), phys.stem_segments)
        origin = pts[0]
        for k in range(phys.stem_segments):
            rel = pts[k] - (pts[k - 1] if k else np.zeros(3))
            name = f"truss{t.id}" if k == 0 else f"truss{t.id}_{k}"
            out.append(f'<body name="{name}" pos="{_f(rel if k else origin)}">')
            seg = float(np.linalg.norm(pts[k + 1] - pts[k]))
            out.append(_hinges(name, PLANT.stem_diameter, seg))
            out.append(
                f'<geom name="{name}_stem" type="capsule" size="{phys.stem_radius:.5g}" '
                f'fromto="0 0 0 {_f(pts[k + 1] - pts[k])}" rgba="0.3 0.5 0.2 1" '
                f'density="{PLANT.tissue_density}" {STEM}/>'
            )
        out.append(f'<body name="node{t.id}" pos="{_f(pts[-1] - pts[-2])}">')
        for b in (b for b in scn.berries if b.truss == t.id):
            out.append(_pedicel(b, pts[-1], phys))
        out.append("</body>" * (phys.stem_segments + 1))
    return out


def _berries(scn: Scenario) -> list[str]:
    out = []
    for b in scn.berries:
        calyx = (
            f'<geom name="berry{b.id}_calyx" type="ellipsoid" size="{b.width * 0.4:.5g} '
            f'{b.width * 0.4:.5g} 0.002" rgba="0.2 0.45 0.12 1" mass="0.0003" {VISUAL}/>'
        )
        out.append(
            f'<body name="berry{b.id}" pos="{_f(b.top)}">'
            f'<joint name="berry{b.id}" type="free"/>'
            f'<geom name="berry{b.id}_fruit" type="mesh" mesh="berry{b.id}" '
            f'material="berry{b.id}" mass="{b.mass:.6g}" '
            f'friction="{PLANT.fruit_friction} 0.01 0.001" {BERRY}/>'
            f"{calyx}</body>"
        )
    return out


def _scene(scn: Scenario) -> list[str]:
    """Tunnel, floor, table gutter and leaves; opens the ``row`` mocap body (which the caller
    closes after adding the trusses) so that the plants move with it."""
    edge, tz = scn.row_edge_y, scn.table_z
    out = [
        '<geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.4" rgba="0.25 0.22 0.18 1" '
        'contype="1" conaffinity="2"/>',
        f'<geom name="tunnel_back" type="box" size="3 0.01 1.5" pos="0 {edge + 0.9} 0.6" '
        f'rgba="0.55 0.55 0.5 1" {VISUAL}/>',
        f'<geom name="tunnel_roof" type="box" size="3 2 0.01" pos="0 0.5 1.4" '
        f'rgba="0.5 0.5 0.48 1" {VISUAL}/>',
    ]
    row = [
        f'<geom name="gutter" type="box" size="0.8 0.12 0.06" pos="0 {edge + 0.12} {tz + 0.06}" '
        f'rgba="0.85 0.85 0.82 1" {VISUAL}/>',
        f'<geom name="growbag" type="box" size="0.8 0.1 0.04" pos="0 {edge + 0.12} {tz + 0.15}" '
        f'rgba="0.12 0.12 0.12 1" {VISUAL}/>',
    ]
    for i, leaf in enumerate(scn.leaves):
        c, s = np.cos(leaf.yaw), np.sin(leaf.yaw)
        # the leaf plane tilted about x by `tilt`, then turned about z by `yaw`
        ct, st = np.cos(leaf.tilt), np.sin(leaf.tilt)
        xaxis = (c, s, 0.0)
        yaxis = (-s * ct, c * ct, st)
        row.append(
            f'<geom name="leaf{i}" type="ellipsoid" size="{_f(leaf.size)}" '
            f'pos="{_f(leaf.pos)}" xyaxes="{_f(xaxis)} {_f(yaxis)}" '
            f'rgba="{_f(leaf.rgba)}" {VISUAL}/>'
        )
    return out + ['<body name="row" mocap="true">'] + row  # closed after the trusses


def _arm(scara: ScaraConfig, grip: GripperConfig) -> list[str]:
    """Links at z = -0.06 (under the gripper, not colliding), the vertical axis carrying the
    gripper so that the ``tip`` site sits exactly at forward(scara, q)."""
    kp = (800.0, 800.0, 8000.0)
    lo, hi = scara.lower, scara.upper
    out = [
        f'<body name="arm_base"><geom type="cylinder" size="0.05 0.1" pos="0 0 -0.2" '
        f'rgba="0.3 0.3 0.32 1" {VISUAL}/>',
        '<body name="link1" pos="0 0 -0.06" gravcomp="1">',
        f'<joint name="theta1" type="hinge" axis="0 0 1" range="{lo[0]} {hi[0]}" '
        'armature="0.4" damping="2"/>',
        f'<geom type="capsule" size="0.025" fromto="0 0 0 {scara.l1} 0 0" mass="1.5" '
        f'rgba="0.6 0.6 0.62 1" {VISUAL}/>',
        f'<body name="link2" pos="{scara.l1} 0 0" gravcomp="1">',
        f'<joint name="theta2" type="hinge" axis="0 0 1" range="{lo[1]} {hi[1]}" '
        'armature="0.3" damping="2"/>',
        f'<geom type="capsule" size="0.02" fromto="0 0 0 {scara.l2} 0 0" mass="1.0" '
        f'rgba="0.6 0.6 0.62 1" {VISUAL}/>',
        f'<body name="gripper" pos="{scara.l2} 0 0.06" gravcomp="1">',
        f'<joint name="z" type="slide" axis="0 0 1" range="{lo[2]} {hi[2]}" armature="4" '
        'damping="20"/>',
        '<site name="tip" size="0.002" rgba="1 1 0 0"/>',
        *_gripper(grip),
        "</body></body></body></body>",
    ]
    acts = [
        f'<position name="a_{j}" joint="{j}" kp="{k}" kv="{2 * np.sqrt(k * m):.4g}"/>'
        for j, k, m in zip(("theta1", "theta2", "z"), kp, (1.2, 0.6, 6.0), strict=True)
    ]
    return out + ["__ACTUATORS__"] + acts


def _gripper(g: GripperConfig) -> list[str]:
    """Cavity walls and floor below the cutter plane, fingers hinged on it."""
    zc, rc, depth = g.cutter_z, g.cavity_radius, g.cavity_depth
    n_walls = 10
    half = rc * np.tan(np.pi / n_walls) + 0.001
    out = []
    for k in range(n_walls):
        a = 2 * np.pi * k / n_walls
        out.append(
            f'<geom type="box" size="0.0015 {half:.5g} {depth / 2:.5g}" '
            f'pos="{rc * np.cos(a):.5g} {rc * np.sin(a):.5g} {zc - depth / 2:.5g}" '
            f'euler="0 0 {a:.5g}" rgba="0.15 0.15 0.15 1" mass="0.01" {GRIP}/>'
        )
    out.append(
        f'<geom name="cavity_floor" type="cylinder" size="{rc + 0.002:.5g} 0.002" '
        f'pos="0 0 {zc - depth:.5g}" rgba="0.15 0.15 0.15 1" mass="0.02" {GRIP}/>'
    )
    out.append(
        f'<geom type="capsule" size="0.012" fromto="0 0 {zc - depth:.5g} 0 0 -0.6" '
        f'rgba="0.5 0.5 0.52 1" mass="0.2" {VISUAL}/>'
    )
    for k in range(g.n_fingers):
        a = 2 * np.pi * k / g.n_fingers
        pos = (g.r_wide * np.cos(a), g.r_wide * np.sin(a), zc)
        axis = (np.sin(a), -np.cos(a), 0.0)  # positive tilt moves the finger top inward
        out.append(
            f'<body name="finger{k}" pos="{_f(pos)}" gravcomp="1">'
            f'<joint name="finger{k}" type="hinge" axis="{_f(axis)}" range="-0.05 1.6" '
            'armature="2e-4" damping="0.02"/>'
            f'<geom name="finger{k}" type="capsule" size="{g.finger_radius}" '
            f'fromto="0 0 0 0 0 {g.finger_length}" rgba="0.9 0.9 0.9 1" mass="0.004" '
            f'friction="0.5 0.01 0.001" {GRIP}/></body>'
        )
    return out


def _finger_actuators(g: GripperConfig) -> list[str]:
    return [
        f'<position name="a_finger{k}" joint="finger{k}" kp="3" kv="0.05"/>'
        for k in range(g.n_fingers)
    ]


def _camera(name: str, cam: CameraConfig) -> str:
    t = cam.camera_to_arm
    x, y = t[:3, 0], -t[:3, 1]  # MuJoCo cameras look along -z with y up
    intr = cam.intrinsics
    return (
        f'<camera name="{name}" pos="{_f(cam.position)}" xyaxes="{_f(x)} {_f(y)}" '
        f'focalpixel="{intr.fx:.6g} {intr.fy:.6g}" resolution="{intr.width} {intr.height}" '
        'sensorsize="0.004 0.003"/>'
    )


def camera_name(index: int) -> str:
    """The MJCF name of camera ``index``: ``d435`` for the first, ``d435_2``, ... after it."""
    return "d435" if index == 0 else f"d435_{index + 1}"


def _camera_and_light(
    scn: Scenario, cam: CameraConfig, extra: Sequence[CameraConfig] = ()
) -> list[str]:
    rgb = np.array(kelvin_to_rgb(scn.light.temperature_k)) * scn.light.intensity
    led = np.array(cam.position) + np.array([0.0, -0.03, 0.08])
    direction = np.subtract(cam.look_at, led)
    return [
        _camera(camera_name(0), cam),
        *(_camera(camera_name(k + 1), c) for k, c in enumerate(extra)),
        f'<light name="led" pos="{_f(led)}" dir="{_f(direction)}" diffuse="{_f(rgb)}" '
        'specular="0.3 0.3 0.3" castshadow="false" cutoff="75" exponent="1"/>',
        f'<light name="tunnel" pos="0 0.3 1.2" dir="0 0 -1" directional="true" '
        f'diffuse="{_f(rgb * 0.35)}" specular="0 0 0" castshadow="false"/>',
        *_sun(scn),
    ]


def _sun(scn: Scenario) -> list[str]:
    """The shadow-casting sunlight of synthetic data (``LightSpec.sun_intensity``), or none."""
    light = scn.light
    if light.sun_intensity <= 0.0:
        return []
    d = np.asarray(light.sun_dir, float)
    pos = np.array([0.0, 0.3, 0.35]) - 1.5 * d / np.linalg.norm(d)
    sun = np.array(kelvin_to_rgb(5800.0)) * light.sun_intensity
    return [
        f'<light name="sun" pos="{_f(pos)}" dir="{_f(d)}" directional="true" '
        f'diffuse="{_f(sun)}" specular="0.4 0.4 0.4" castshadow="true"/>'
    ]


def build_xml(
    scn: Scenario,
    scara: ScaraConfig,
    grip: GripperConfig,
    cam: CameraConfig,
    phys: PhysicsConfig | None = None,
    extra_cameras: Sequence[CameraConfig] = (),
) -> str:
    """The complete MJCF document for ``scn`` with the robot and camera (and ``extra_cameras``,
    named by :func:`camera_name`; cameras do not touch the physics)."""
    phys = phys or PhysicsConfig()
    arm = _arm(scara, grip)
    split = arm.index("__ACTUATORS__")
    amb = scn.light.ambient
    intr = cam.intrinsics
    # a weld at the calyx: the berry swings rigidly with its pedicel (a compound pendulum about
    # the node); the pedicel's bending is lumped into its node hinges
    weld = [
        f'<weld name="cut{b.id}" body1="berry{b.id}" body2="ped{b.id}_0" solref="0.008 1"/>'
        for b in scn.berries
    ]
    exclude = [f'<exclude body1="berry{b.id}" body2="ped{b.id}_0"/>' for b in scn.berries]
    parts = [
        '<mujoco model="strawberry_row">',
        '<compiler angle="radian"/>',
        f'<option timestep="{phys.timestep}" integrator="implicitfast" iterations="15" '
        'ls_iterations="8" tolerance="1e-6"><flag warmstart="enable"/></option>',
        f'<visual><global offwidth="{intr.width}" offheight="{intr.height}"/>'
        f'<headlight ambient="{amb} {amb} {amb}" diffuse="0 0 0" specular="0 0 0"/>'
        f'<quality shadowsize="{2048 if scn.light.sun_intensity > 0 else 0}" offsamples="0"/>'
        '<map znear="0.05" zfar="10"/></visual>',
        '<statistic extent="1" center="0 0.3 0.3"/>',
        "<asset>",
        *_berry_assets(scn),
        "</asset>",
        "<worldbody>",
        *_scene(scn),
        *_camera_and_light(scn, cam, extra_cameras),
        *_trusses(scn, phys),
        "</body>",
        *arm[:split],
        *_berries(scn),
        "</worldbody>",
        "<contact>",
        *exclude,
        "</contact>",
        "<equality>",
        *weld,
        "</equality>",
        "<actuator>",
        *arm[split + 1 :],
        *_finger_actuators(grip),
        "</actuator>",
        "</mujoco>",
    ]
    return "\n".join(parts)
