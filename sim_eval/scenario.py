"""Seeded scenarios: a strawberry table row with one target berry and its obstacle cluster.

A :class:`Scenario` is plain data (tuples of floats, no MuJoCo); :mod:`strawpick.sim_eval.mjcf`
turns it into a model. All positions are in the world frame, which is the arm frame (SCARA base
on joint 1's axis, z up), in metres. The row runs along x; its gutter's front edge is at
``y = row_edge_y`` and berries hang in front of it, facing the robot at the origin.

The obstacle layout follows the paper's region of interest around the target (Fig. 5): a bottom
layer 80 mm deep below the target's bottom with radius 2 r_gri, a central layer as high as the
target's box with radius 2 r_gri, and a top layer 40 mm above its top with radius 3 r_gri
(r_gri = 17.5 mm).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from strawpick.config import check_range, spec
from strawpick.errors import InvalidInputError
from strawpick.runtime.picking_config import GripperConfig
from strawpick.sim_eval.plant import DAMPING_RATIO

KINDS: tuple[str, ...] = ("isolated", "bottom", "central", "top", "cluster", "swing")
LAYERS: tuple[str, ...] = ("bottom", "central", "top")
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class BerrySpec:
    """One berry. top: (3,) the calyx point where the peduncle ends, world frame, metres.

    length: tip-to-calyx height [m]; width: widest diameter [m]; mass [kg]; rgba: fruit colour;
    shape: 0 = ellipsoid .. 1 = cone; layer: where the generator put it ("target", a layer name,
    or "background"); swing: (3,) initial velocity of the berry [m/s]. peduncle_length: the
    pedicel's length from ``pedicel_from`` (its truss's branch node; None: straight above the
    calyx) to the calyx [m]. damping_ratio: of its swing (:data:`plant.DAMPING_RATIO`). jam: how
    far [m] its rest position lies inside the target (a jammed central obstacle, pressed
    against the target once settled; 0 for every other berry).
    """

    id: int
    cls: str
    truss: int
    top: Vec3
    length: float
    width: float
    mass: float
    rgba: tuple[float, float, float, float]
    shape: float
    peduncle_length: float
    layer: str
    swing: Vec3 = (0.0, 0.0, 0.0)
    pedicel_from: Vec3 | None = None
    damping_ratio: float = 0.12
    jam: float = 0.0

    @property
    def center(self) -> np.ndarray:
        return np.array(self.top) - np.array([0.0, 0.0, self.length / 2])

    @property
    def attach(self) -> np.ndarray:
        """(3,) where the pedicel leaves the truss: its branch node, else above the calyx."""
        if self.pedicel_from is not None:
            return np.array(self.pedicel_from, dtype=np.float64)
        return np.array(self.top) + np.array([0.0, 0.0, self.peduncle_length])


@dataclass(frozen=True)
class TrussSpec:
    """A truss: a stem from ``anchor`` (the crown's exit over the gutter edge) to ``node``, the
    branch point where its berries' pedicels meet, a few centimetres above the berries."""

    id: int
    anchor: Vec3
    node: Vec3


@dataclass(frozen=True)
class LeafSpec:
    """A leaf (visual occluder): ellipsoid half-sizes ``size`` at ``pos``, tilted ``tilt`` rad."""

    pos: Vec3
    size: Vec3
    tilt: float
    yaw: float
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class LightSpec:
    """The picking system's LED panel: intensity (diffuse scale) and colour temperature [K]."""

    intensity: float = 0.8
    temperature_k: float = 5500.0
    ambient: float = 0.15
    #: Sunlight through the tunnel (synthetic data only, ``strawpick.sim_eval.domain``): a
    #: directional light along ``sun_dir`` that casts shadows; 0 (the default) adds none.
    sun_intensity: float = 0.0
    sun_dir: Vec3 = (0.0, 0.3, -1.0)


@dataclass(frozen=True)
class Disturbances:
    """wind: (time [s], berry id, force (3,) [N], duration [s]) impulses; shake: platform
    oscillation amplitude [m] and frequency [Hz] along x."""

    wind: tuple[tuple[float, int, Vec3, float], ...] = ()
    shake_amplitude: float = 0.0
    shake_hz: float = 0.0


@dataclass(frozen=True)
class Scenario:
    kind: str
    seed: int
    target: int
    berries: tuple[BerrySpec, ...]
    trusses: tuple[TrussSpec, ...]
    leaves: tuple[LeafSpec, ...]
    light: LightSpec
    disturbances: Disturbances
    table_z: float
    row_edge_y: float

    def berry(self, berry_id: int) -> BerrySpec:
        for b in self.berries:
            if b.id == berry_id:
                return b
        raise KeyError(f"scenario {self.kind}/{self.seed}: no berry {berry_id}")


@dataclass(frozen=True)
class ScenarioConfig:
    """How scenes are drawn. ``layer_counts`` (bottom, central, top) overrides the kind's."""

    r_gri: float = spec(
        GripperConfig().r_gri, unit="m", lo=0.005, hi=0.1, help="the ring's clear radius"
    )
    layer_counts: tuple[int, int, int] | None = None
    n_background: int = spec(4, lo=0, hi=40, help="berries along the row outside the RoI")
    p_touching: float = spec(0.3, lo=0.0, hi=1.0, help="central obstacle touches the target")
    p_jammed: float = spec(
        0.25, lo=0.0, hi=1.0, help="central obstacle rests pressed into the target"
    )
    jam_depth: tuple[float, float] = spec(
        (0.001, 0.003), unit="m", lo=0.0, hi=0.01, help="jammed obstacle's rest overlap"
    )
    node_height: tuple[float, float] = spec(
        (0.025, 0.045), unit="m", lo=0.005, hi=0.15, help="branch node above the highest calyx"
    )
    p_same_truss: float = spec(0.5, lo=0.0, hi=1.0, help="obstacle on the target's truss")
    p_hidden: float = spec(0.2, lo=0.0, hi=1.0, help="central obstacle behind the target")
    p_unripe_obstacle: float = spec(0.5, lo=0.0, hi=1.0)
    n_leaves: int = spec(4, lo=0, hi=40)
    berry_aspect: tuple[float, float] = spec(
        (0.75, 0.95), lo=0.3, hi=2.0, help="berry width / length, drawn uniformly"
    )
    table_z: float = spec(0.46, unit="m", lo=0.1, hi=2.0, help="gutter bottom height")
    row_edge_y: float = spec(0.35, unit="m", lo=0.05, hi=2.0, help="gutter front edge")
    target_top_z: tuple[float, float] = spec((0.33, 0.36), unit="m", lo=0.0, hi=2.0)
    swing_speed: float = spec(0.15, unit="m/s", lo=0.0, hi=2.0, help="swing kind: initial")
    view_from: Vec3 = (0.0, 0.0, 0.25)
    bottom_gap: tuple[float, float] = spec(
        (0.003, 0.045), unit="m", lo=0.0, hi=0.08, help="bottom obstacle's top below the target"
    )
    top_gap: tuple[float, float] = spec(
        (0.005, 0.035), unit="m", lo=0.0, hi=0.04, help="top obstacle's bottom above the target"
    )
    central_gap: tuple[float, float] = spec(
        (0.001, 0.035), unit="m", lo=0.0, hi=0.1, help="central obstacle beyond contact"
    )
    radial: tuple[float, float] = spec(
        (0.0, 1.0), lo=0.0, hi=1.0, help="bottom/top obstacle distance, fraction of layer radius"
    )

    def __post_init__(self) -> None:
        check_range(self)
        for name in (
            "bottom_gap",
            "top_gap",
            "central_gap",
            "radial",
            "target_top_z",
            "jam_depth",
            "node_height",
        ):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"ScenarioConfig.{name}: range {lo} .. {hi} is reversed")
        if self.layer_counts is not None and (
            len(self.layer_counts) != 3 or min(self.layer_counts) < 0 or max(self.layer_counts) > 6
        ):
            raise ValueError(
                f"ScenarioConfig.layer_counts: expected 3 counts in 0..6, got {self.layer_counts}"
            )


_KIND_COUNTS = {
    "isolated": ((0, 0), (0, 0), (0, 0)),
    "bottom": ((1, 2), (0, 0), (0, 0)),
    "central": ((0, 0), (1, 3), (0, 0)),
    "top": ((0, 0), (0, 0), (1, 2)),
    "cluster": ((0, 2), (1, 3), (0, 2)),
    "swing": ((0, 1), (0, 1), (0, 0)),
}


def kelvin_to_rgb(kelvin: float) -> tuple[float, float, float]:
    """Approximate RGB (0..1) of a black body at ``kelvin`` (Tanner Helland's fit)."""
    t = kelvin / 100.0
    r = 1.0 if t <= 66 else 1.2930 * (t - 60) ** -0.1332
    g = 0.3901 * np.log(t) - 0.6318 if t <= 66 else 1.1298 * (t - 60) ** -0.0755
    b = 1.0 if t >= 66 else (0.0 if t <= 19 else 0.5432 * np.log(t - 10) - 1.1962)
    return tuple(float(np.clip(c, 0.0, 1.0)) for c in (r, g, b))  # type: ignore[return-value]


def _berry_looks(
    rng: np.random.Generator, cls: str, aspect: tuple[float, float] = (0.75, 0.95)
) -> tuple[float, float, float, tuple]:
    """(length, width, mass, rgba) for a ripe (25-40 mm, 12-25 g) or unripe (12-30 mm) berry;
    width = length x U(aspect)."""
    if cls == "ripe":
        length = rng.uniform(0.025, 0.040)
        mass = 0.012 + (length - 0.025) / 0.015 * 0.013 * rng.uniform(0.85, 1.0)
        rgba: tuple[float, ...] = (
            rng.uniform(0.70, 0.92),
            rng.uniform(0.03, 0.14),
            rng.uniform(0.04, 0.12),
            1.0,
        )
    else:
        length = rng.uniform(0.012, 0.030)
        mass = 0.5 * 1000.0 * np.pi / 6 * length**3 * 0.8
        t = rng.uniform(0.0, 1.0)  # green -> white
        green, white = np.array([0.40, 0.62, 0.20]), np.array([0.86, 0.86, 0.70])
        rgba = (*(green * (1 - t) + white * t).tolist(), 1.0)
    width = length * rng.uniform(*aspect)
    return float(length), float(width), float(max(mass, 0.001)), tuple(float(c) for c in rgba)


def _overlaps(a: BerrySpec, b: BerrySpec, gap: float = 0.001) -> bool:
    """Do two berries (as vertical capsules) come closer than ``gap``? (A jammed obstacle may
    overlap the target by its ``jam``.)"""
    if "target" in (a.layer, b.layer) and max(a.jam, b.jam) > 0:
        gap = -max(a.jam, b.jam) - 0.0005
    ra, rb = a.width / 2, b.width / 2
    horiz = float(np.hypot(a.top[0] - b.top[0], a.top[1] - b.top[1]))
    za = (a.top[2] - a.length + ra, a.top[2] - ra)
    zb = (b.top[2] - b.length + rb, b.top[2] - rb)
    dz = max(0.0, max(za[0], zb[0]) - min(za[1], zb[1]))
    return float(np.hypot(horiz, dz)) < ra + rb + gap


class _Draw:
    """The state of one draw: berries so far and the trusses they hang on."""

    def __init__(self, cfg: ScenarioConfig, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.berries: list[BerrySpec] = []
        self.truss_of: dict[int, list[int]] = {}

    def add(
        self,
        cls: str,
        center_xy: np.ndarray,
        top_z: float,
        layer: str,
        truss: int,
        looks: tuple | None = None,
        jam: float = 0.0,
    ) -> BerrySpec | None:
        length, width, mass, rgba = looks or _berry_looks(self.rng, cls, self.cfg.berry_aspect)
        berry = BerrySpec(
            id=len(self.berries),
            cls=cls,
            truss=truss,
            top=(float(center_xy[0]), float(center_xy[1]), float(top_z)),
            length=length,
            width=width,
            mass=mass,
            rgba=rgba,
            shape=float(self.rng.uniform(0.2, 0.8)),
            peduncle_length=0.0,
            layer=layer,
            jam=jam,
        )
        if any(_overlaps(berry, other) for other in self.berries):
            return None
        self.berries.append(berry)
        self.truss_of.setdefault(truss, []).append(berry.id)
        return berry


def _obstacle(draw: _Draw, target: BerrySpec, layer: str) -> BerrySpec | None:
    """Place one obstacle in ``layer`` of the target's RoI; None after 40 failed tries."""
    cfg, rng = draw.cfg, draw.rng
    cls = "unripe" if rng.random() < cfg.p_unripe_obstacle else "ripe"
    same = rng.random() < cfg.p_same_truss
    truss = target.truss if same else max(draw.truss_of) + 1
    t_bottom = target.top[2] - target.length
    t_xy = np.array(target.top[:2])
    view = t_xy - np.array(cfg.view_from[:2])
    view_angle = float(np.arctan2(view[1], view[0]))
    # drawn once, so that retries keep a jammed obstacle jammed
    jammed = layer == "central" and rng.random() < cfg.p_jammed
    jam = 0.0
    for _ in range(40):
        looks = _berry_looks(rng, cls, cfg.berry_aspect)
        length, width = looks[0], looks[1]
        if layer == "bottom":
            top_z = t_bottom - rng.uniform(*cfg.bottom_gap)
            top_z = max(top_z, t_bottom - 0.075 + length / 2)  # centre inside the 80 mm layer
            dist = rng.uniform(cfg.radial[0] * 2 * cfg.r_gri, cfg.radial[1] * 2 * cfg.r_gri)
            angle = rng.uniform(-np.pi, np.pi)
        elif layer == "central":
            center_z = target.top[2] - target.length / 2 + rng.uniform(-0.4, 0.4) * target.length
            top_z = center_z + length / 2
            contact = (target.width + width) / 2
            touching = rng.random() < cfg.p_touching
            lo = cfg.central_gap[0]
            slack = max(lo, min(cfg.central_gap[1], 2 * cfg.r_gri - contact))
            dist = contact + (0.0005 if touching else rng.uniform(lo, slack))
            if jammed:
                # widest rings (0.2 length under the calyx) level, overlapping by ``jam``
                jam = float(rng.uniform(*cfg.jam_depth))
                top_z = target.top[2] - 0.2 * target.length + 0.2 * length
                dist = contact - jam
            hidden = rng.random() < cfg.p_hidden
            angle = view_angle + rng.uniform(-0.3, 0.3) if hidden else rng.uniform(-np.pi, np.pi)
        else:
            top_z = target.top[2] + rng.uniform(*cfg.top_gap) + length
            r_top = 3 * cfg.r_gri
            dist = rng.uniform(max(0.01, cfg.radial[0] * r_top), cfg.radial[1] * r_top)
            angle = rng.uniform(-np.pi, np.pi)
        xy = t_xy + dist * np.array([np.cos(angle), np.sin(angle)])
        berry = draw.add(cls, xy, top_z, layer, truss, looks, jam)
        if berry is not None:
            return berry
    return None


def _background(draw: _Draw, target: BerrySpec, count: int) -> None:
    """Berries along the row, more than the top layer's radius + 30 mm from the target."""
    cfg, rng = draw.cfg, draw.rng
    clear = 3 * cfg.r_gri + 0.03
    placed, tries = 0, 0
    while placed < count and tries < 60 * max(count, 1):
        tries += 1
        x = rng.uniform(-0.25, 0.25)
        if abs(x - target.top[0]) < clear:
            continue
        y = cfg.row_edge_y - rng.uniform(0.01, 0.04)
        cls = "ripe" if rng.random() < 0.5 else "unripe"
        truss = max(draw.truss_of) + 1
        neighbour = [
            b for b in draw.berries if b.layer == "background" and abs(b.top[0] - x) < 0.05
        ]
        if neighbour and rng.random() < 0.5:
            truss = neighbour[0].truss
        top_z = rng.uniform(cfg.target_top_z[0] - 0.04, cfg.target_top_z[1] + 0.02)
        if draw.add(cls, np.array([x, y]), top_z, "background", truss) is not None:
            placed += 1


def _hang(
    draw: _Draw, cfg: ScenarioConfig, zeta_rng: np.random.Generator
) -> tuple[list[BerrySpec], list[TrussSpec]]:
    """Give every truss its crown and branch node and every berry its pedicel and damping.

    The node sits above the truss's berries (their mean x, y), ``node_height`` above the highest
    calyx and at least 15 mm under the gutter; each pedicel runs straight from the node to its
    calyx. The crown (``anchor``) is on the gutter's front edge near the node's x.
    """
    rng = draw.rng
    berries = list(draw.berries)
    trusses = []
    for truss_id, members in sorted(draw.truss_of.items()):
        group = [berries[i] for i in members]
        xy = np.mean([b.top[:2] for b in group], axis=0)
        node_z = max(b.top[2] for b in group) + rng.uniform(*cfg.node_height)
        node_z = min(node_z, cfg.table_z - 0.015)
        node = (float(xy[0]), float(xy[1]), float(node_z))
        anchor = (float(xy[0] + rng.uniform(-0.02, 0.02)), cfg.row_edge_y, cfg.table_z)
        trusses.append(TrussSpec(truss_id, anchor, node))
        for b in group:
            berries[b.id] = replace(
                b,
                peduncle_length=float(np.linalg.norm(np.subtract(node, b.top))),
                pedicel_from=node,
                damping_ratio=float(zeta_rng.uniform(*DAMPING_RATIO)),
            )
    return berries, trusses


def _leaves(rng: np.random.Generator, cfg: ScenarioConfig, n: int) -> tuple[LeafSpec, ...]:
    leaves = []
    for _ in range(n):
        pos = (
            float(rng.uniform(-0.3, 0.3)),
            float(cfg.row_edge_y - rng.uniform(-0.02, 0.06)),
            float(cfg.table_z - rng.uniform(0.0, 0.08)),
        )
        size = (float(rng.uniform(0.025, 0.045)), float(rng.uniform(0.02, 0.035)), 0.0015)
        green = rng.uniform(0.6, 1.0)
        rgba = (0.12 * green, 0.42 * green, 0.10 * green, 1.0)
        leaves.append(
            LeafSpec(
                pos,
                size,
                float(rng.uniform(0.6, 1.4)),
                float(rng.uniform(-0.5, 0.5)),
                rgba,
            )
        )
    return tuple(leaves)


def generate(kind: str, seed: int, cfg: ScenarioConfig | None = None) -> Scenario:
    """The scenario ``kind`` (one of :data:`KINDS`) drawn from ``seed``; same seed, same scene."""
    if kind not in KINDS:
        raise InvalidInputError(f"scenario kind {kind!r} is not one of {', '.join(KINDS)}")
    cfg = cfg or ScenarioConfig()
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    draw = _Draw(cfg, rng)
    target_xy = np.array([rng.uniform(-0.05, 0.05), cfg.row_edge_y - rng.uniform(0.015, 0.03)])
    target = draw.add("ripe", target_xy, rng.uniform(*cfg.target_top_z), "target", 0)
    assert target is not None
    counts = cfg.layer_counts or tuple(
        int(rng.integers(lo, hi + 1)) for lo, hi in _KIND_COUNTS[kind]
    )
    for layer, count in zip(LAYERS, counts, strict=True):
        for _ in range(count):
            _obstacle(draw, target, layer)
    _background(draw, target, cfg.n_background)
    zeta_rng = np.random.default_rng([seed, KINDS.index(kind), 1])  # a stream of its own
    berries, trusses = _hang(draw, cfg, zeta_rng)
    wind: tuple = ()
    if kind == "swing":
        angle = rng.uniform(-np.pi, np.pi)
        v = cfg.swing_speed * np.array([np.cos(angle), np.sin(angle), 0.0])
        berries[0] = replace(berries[0], swing=(float(v[0]), float(v[1]), 0.0))
        wind = tuple(
            (
                float(rng.uniform(0.5, 4.0)),
                int(rng.integers(len(berries))),
                (float(rng.normal(0, 0.05)), float(rng.normal(0, 0.05)), 0.0),
                0.1,
            )
            for _ in range(2)
        )
    light = LightSpec(
        float(rng.uniform(0.6, 1.1)), float(rng.uniform(4000, 6500)), float(rng.uniform(0.1, 0.3))
    )
    return Scenario(
        kind,
        seed,
        0,
        tuple(berries),
        tuple(trusses),
        _leaves(rng, cfg, cfg.n_leaves),
        light,
        Disturbances(wind=wind),
        cfg.table_z,
        cfg.row_edge_y,
    )


def with_shake(scenario: Scenario, amplitude: float, hz: float) -> Scenario:
    """The same scene on a platform that shakes along x (amplitude [m], frequency [Hz])."""
    return replace(
        scenario,
        disturbances=replace(scenario.disturbances, shake_amplitude=amplitude, shake_hz=hz),
    )


@dataclass(frozen=True)
class Placement:
    """A hand-placed berry for :func:`custom`: calyx at (x, y, top_z) [m], arm frame."""

    x: float
    y: float
    top_z: float
    cls: str = "ripe"
    length: float = 0.035
    mass: float = 0.02
    truss: int = 0
    peduncle: float = 0.05
    swing: Vec3 = (0.0, 0.0, 0.0)
    damping_ratio: float = 0.12


def custom(
    placements: list[Placement] | tuple[Placement, ...],
    *,
    kind: str = "isolated",
    table_z: float = 0.46,
    row_edge_y: float = 0.35,
) -> Scenario:
    """A scenario from hand-placed berries (berry 0 is the target), for tests and demos.

    Each truss's branch node sits above its berries' mean x, y at the height of the highest
    calyx + ``peduncle``; every pedicel runs from it to its calyx (a lone berry hangs straight
    down on a pedicel of ``peduncle``). No leaves, no wind.
    """
    berries = []
    for i, p in enumerate(placements):
        rgba = (0.82, 0.08, 0.08, 1.0) if p.cls == "ripe" else (0.45, 0.65, 0.22, 1.0)
        berries.append(
            BerrySpec(
                i,
                p.cls,
                p.truss,
                (p.x, p.y, p.top_z),
                p.length,
                0.85 * p.length,
                p.mass,
                rgba,
                0.5,
                p.peduncle,
                "target" if i == 0 else "custom",
                p.swing,
                damping_ratio=p.damping_ratio,
            )
        )
    trusses = []
    for t in sorted({b.truss for b in berries}):
        group = [b for b in berries if b.truss == t]
        xy = np.mean([b.top[:2] for b in group], axis=0)
        node_z = max(float(b.attach[2]) for b in group)
        if node_z >= table_z:
            raise ValueError(f"custom scenario: truss {t} node {node_z:.3f} m above the table")
        node = (float(xy[0]), float(xy[1]), node_z)
        trusses.append(TrussSpec(t, (float(xy[0]), row_edge_y, table_z), node))
        for b in group:
            berries[b.id] = replace(
                b,
                peduncle_length=float(np.linalg.norm(np.subtract(node, b.top))),
                pedicel_from=node,
            )
    return Scenario(
        kind,
        0,
        0,
        tuple(berries),
        tuple(trusses),
        (),
        LightSpec(),
        Disturbances(),
        table_z,
        row_edge_y,
    )
