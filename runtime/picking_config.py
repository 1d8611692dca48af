"""The picking runtime's configuration: gripper, planner, control and policy, in SI units.

Frozen dataclasses whose defaults carry the paper's values (Section 2.3), converted once from
the paper's millimetres to metres. Each is validated in ``__post_init__``; a YAML file is read
with :func:`load_picking_config` (``configs/runtime.yaml`` is the default), where an unknown key
or a value outside a field's range (a length given in mm, say) is an error naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from strawpick.config import ConfigError, check_range, load_yaml, spec
from strawpick.runtime.control.kinematics import ScaraConfig

#: The picking policies, chosen by name (see :mod:`strawpick.runtime.control.policies`).
METHODS: tuple[str, ...] = ("direct", "look_once", "hybrid_single_look", "hybrid", "hybrid_plus")

Method = Literal["direct", "look_once", "hybrid_single_look", "hybrid", "hybrid_plus"]
SelectionOrder = Literal["fewest_obstacles", "lowest"]


@dataclass(frozen=True)
class GripperConfig:
    """The ring gripper: r_gri, the radius of the ring's clear opening.

    The paper's gripper fingers have a 35 mm aperture diameter (Section 3.1.2), taken here
    between the open fingers' inner surfaces, so r_gri = 17.5 mm; it is also the radius the
    planner's layers and risk circle scale with. The paper states the gripper's tolerance to
    positional error as "roughly the half of the aperture diameter of the gripper fingers",
    i.e. r_gri itself (:attr:`tolerance`). The simulated gripper
    (:class:`strawpick.sim_eval.rig.GripperConfig`) extends this class, so the ring's size is
    one fact.
    """

    r_gri: float = spec(
        0.0175, unit="m", lo=0.003, hi=0.1, help="clear opening radius (finger inner surfaces)"
    )

    def __post_init__(self) -> None:
        check_range(self)

    @property
    def aperture(self) -> float:
        """Clear aperture diameter [m] between the open fingers' inner surfaces."""
        return 2 * self.r_gri

    @property
    def tolerance(self) -> float:
        """Positional error [m] the open ring still captures: half the aperture (the paper)."""
        return self.aperture / 2


@dataclass(frozen=True)
class PlannerConfig:
    """The separation planner's parameters (paper, Section 2.3), metres.

    Layer radii are multiples of r_gri: bottom and central 2 r_gri, top 3 r_gri. ``k_central``
    and ``k_top`` cap the drag magnitude at k r_gri (Eq. 5).

    obstacle_extent: False is the paper read literally, obstacles as their centroids (the risk
    test and Eq. 5's risk circles of radius r_risk around each obstacle's centre). True adds
    each obstacle's horizontal radius (half its box length): the risk circle then keeps the
    ring r_risk - r_gri = delta clear of the obstacle's *surface*, and an obstacle whose body
    reaches into a layer's cylinder belongs to it. None lets the method choose.
    """

    delta: float = spec(0.008, unit="m", lo=0.0, hi=0.05, help="risk circle tolerance")
    h_bot: float = spec(0.08, unit="m", lo=0.005, hi=0.3, help="bottom layer height")
    h_top: float = spec(0.04, unit="m", lo=0.005, hi=0.3, help="top layer height")
    bottom_radius_factor: float = spec(2.0, lo=1.0, hi=5.0, help="r_bot / r_gri")
    central_radius_factor: float = spec(2.0, lo=1.0, hi=5.0, help="r_cen / r_gri")
    top_radius_factor: float = spec(3.0, lo=1.0, hi=5.0, help="r_top / r_gri")
    offset_push: float = spec(0.001, unit="m", lo=0.0, hi=0.02, help="P0, P1 below the target")
    low_offset: float = spec(0.03, unit="m", lo=0.0, hi=0.1, help="P1,l below P1")
    group_threshold: float = spec(0.010, unit="m", lo=0.0, hi=0.05, help="Eq. 1 threshold")
    step_z: float = spec(0.015, unit="m", lo=0.001, hi=0.1, help="Eq. 2 step")
    k_central: float = spec(1.0, lo=0.0, hi=5.0, help="drag cap / r_gri, central layer")
    k_top: float = spec(2.0, lo=0.0, hi=5.0, help="drag cap / r_gri, top layer")
    zigzag_segments: int = spec(4, lo=1, hi=20, help="look_once: linear moves per zig-zag push")
    # None: the method decides (False for the paper's methods, True for hybrid_plus)
    obstacle_extent: bool | None = None

    def __post_init__(self) -> None:
        check_range(self)


@dataclass(frozen=True)
class ControlConfig:
    """The hybrid visual controller (paper Fig. 7, Fig. 8) and the motions around it."""

    p0_threshold: float = spec(0.010, unit="m", lo=0.0005, hi=0.05, help="servo settles at P0")
    p1_threshold: float = spec(0.005, unit="m", lo=0.0005, hi=0.05, help="servo settles at P1")
    gain: float = spec(3.0, unit="1/s", lo=0.1, hi=50.0, help="proportional gain on joint error")
    dt: float = spec(0.02, unit="s", lo=0.001, hi=0.5, help="control and polling period")
    servo_timeout: float = spec(8.0, unit="s", lo=0.1, hi=120.0, help="give up a servo after")
    move_timeout: float = spec(15.0, unit="s", lo=0.1, hi=120.0, help="give up a move after")
    stall_time: float = spec(1.0, unit="s", lo=0.05, hi=30.0, help="window of the stall check")
    stall_distance: float = spec(0.001, unit="m", lo=0.0, hi=0.05, help="less is a stall")
    speed_scale: float = spec(0.5, lo=0.01, hi=1.0, help="open-loop moves, x the speed limits")
    max_rounds_stage2: int = spec(5, lo=1, hi=50, help="rounds (stages 2-3) without the berry")
    max_rounds_stage3: int = spec(12, lo=1, hi=100, help="safety bound on stage-3 rounds")
    detach_down: float = spec(0.03, unit="m", lo=0.0, hi=0.2, help="move down after closing")
    approach_below: float = spec(0.08, unit="m", lo=0.0, hi=0.3, help="pre-approach under P0")
    gripper_timeout: float = spec(3.0, unit="s", lo=0.1, hi=30.0, help="fingers must settle")
    # hybrid_plus only
    waypoint_threshold: float = spec(0.002, unit="m", lo=0.0005, hi=0.05, help="closed-loop drag")
    waypoint_timeout: float = spec(2.0, unit="s", lo=0.1, hi=30.0, help="then keep the last B")
    max_repush: int = spec(2, lo=0, hi=10, help="bottom re-checks after stage 1")
    repush_drop: float = spec(0.02, unit="m", lo=0.0, hi=0.1, help="under P0 before a re-push")
    predict_window: int = spec(6, lo=2, hi=50, help="snapshots used for motion prediction")
    predict_horizon: float = spec(0.12, unit="s", lo=0.0, hi=2.0, help="latency to predict over")
    predict_max_shift: float = spec(0.03, unit="m", lo=0.0, hi=0.2, help="cap on the prediction")
    # hybrid_plus's closed visual loop in every stage (docs/planner.md, "Closed visual loop");
    # False restores its earlier behaviour (the ablation hybrid_plus-no_loop)
    visual_loop: bool = True
    loop_max_shift: float = spec(
        0.008, unit="m", lo=0.0, hi=0.2, help="cap on the prediction from stage 2 on (loop)"
    )

    def __post_init__(self) -> None:
        check_range(self)
        if not isinstance(self.visual_loop, bool):
            raise ConfigError(
                f"ControlConfig.visual_loop = {self.visual_loop!r}: expected true or false"
            )
        if self.p1_threshold > self.p0_threshold:
            raise ConfigError(
                f"ControlConfig.p1_threshold = {self.p1_threshold} must not exceed "
                f"p0_threshold = {self.p0_threshold}"
            )


#: hybrid_plus's failure recoveries (:mod:`strawpick.runtime.control.recovery`), by name.
RECOVERIES: tuple[str, ...] = ("pushed_up", "captured")


@dataclass(frozen=True)
class RecoveryConfig:
    """hybrid_plus's failure detection and recovery (docs/planner.md, "Recoveries"), from the
    robot's own IR sensors and views only. Each recovery is switched on by its flag (an
    ablation turns one off), bounded by its tries per pick, and all of them together by
    ``max_time`` seconds per pick (then the pick goes on as hybrid would).

    pushed_up: in stage 3, the tip has risen ``pushed_up_travel`` above the target's top (as
    seen when stage 3 began) and the upper IR sensor has not seen the berry past the cutter:
    the berry rides on the fingers. Lower ``pushed_up_drop`` under the target's bottom, wait
    ``settle_s``, look again and separate again (stages 2 and 3 re-planned).
    captured: before cutting, the lower IR sensor sees a berry while the target is seen
    outside the ring (``ring_margin`` beyond r_gri), another berry's box is seen in the ring,
    or an obstacle that lay in the ring's path vanished as the ring passed it: open wide,
    lower ``pushed_up_drop`` under the target's bottom, wait, re-open, separate again.
    After each recovery the planner drags farther (``k_central`` and ``k_top`` +
    ``drag_gain``, the central cap at most the top's) with a wider risk circle (``delta`` +
    ``delta_gain``) for the rest of the pick: the same drag again would meet the same failure.
    """

    pushed_up: bool = True
    captured: bool = True
    pushed_up_tries: int = spec(2, lo=0, hi=10, help="pushed-up recoveries per pick")
    captured_tries: int = spec(2, lo=0, hi=10, help="captured-obstacle recoveries per pick")
    max_time: float = spec(12.0, unit="s", lo=0.0, hi=120.0, help="all recoveries of a pick")
    pushed_up_travel: float = spec(
        0.06, unit="m", lo=0.005, hi=0.3, help="rise above the target's top that should cut"
    )
    pushed_up_drop: float = spec(
        0.02, unit="m", lo=0.0, hi=0.2, help="lower the tip this far under the target's bottom"
    )
    ring_margin: float = spec(0.005, unit="m", lo=0.0, hi=0.05, help="outside r_gri + this")
    settle_s: float = spec(0.5, unit="s", lo=0.0, hi=5.0, help="wait after lowering")
    drag_gain: float = spec(1.0, lo=0.0, hi=3.0, help="each recovery: k_central, k_top + this")
    delta_gain: float = spec(0.005, unit="m", lo=0.0, hi=0.03, help="each recovery: delta + this")

    def __post_init__(self) -> None:
        check_range(self)

    def without(self, names: tuple[str, ...]) -> RecoveryConfig:
        """This config with the recoveries ``names`` switched off."""
        for n in names:
            if n not in RECOVERIES:
                raise ConfigError(f"RecoveryConfig: unknown recovery {n!r}; known {RECOVERIES}")
        return replace(self, **dict.fromkeys(names, False))


@dataclass(frozen=True)
class PickingConfig:
    """Everything a pick needs: which policy, the gripper, the planner, the control, the arm.

    home: (3,) joints [rad, rad, m] the harvest loop returns to between targets.
    selection: the target order of :func:`strawpick.runtime.control.selection.select_target`.
    target_class / obstacle_classes: the detector's class names of the berries picked and of
    those only avoided (:mod:`strawpick.runtime.class_roles`: every class of the model must be
    one or the other).
    log_path: a JSONL file every pick appends its log to, or None.
    """

    method: Method = spec("hybrid", help="picking policy")
    gripper: GripperConfig = field(default_factory=GripperConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)  # hybrid_plus only
    scara: ScaraConfig = field(default_factory=ScaraConfig)
    selection: SelectionOrder = "fewest_obstacles"
    home: tuple[float, float, float] = spec(
        (0.0, 1.2, 0.05), unit="rad, rad, m", lo=-np.pi, hi=np.pi, help="joints between targets"
    )
    target_class: str = "ripe"
    obstacle_classes: tuple[str, ...] = ("unripe",)
    log_path: Path | None = None

    def __post_init__(self) -> None:
        check_range(self)
        if not self.target_class.strip():
            raise ConfigError("PickingConfig.target_class: the name of a class is needed")
        if self.method not in METHODS:
            raise ConfigError(f"PickingConfig.method = {self.method!r} is not one of {METHODS}")
        if self.selection not in ("fewest_obstacles", "lowest"):
            raise ConfigError(f"PickingConfig.selection = {self.selection!r} is not known")


def planner_for(cfg: PickingConfig) -> PlannerConfig:
    """The planner config with ``obstacle_extent`` resolved for ``cfg.method``: unless set,
    hybrid_plus plans with the obstacles' extents (its answer to Table 2's failure 8, drags too
    short to clear a whole berry), the other methods with centroids as the paper does."""
    if cfg.planner.obstacle_extent is not None:
        return cfg.planner
    return replace(cfg.planner, obstacle_extent=cfg.method == "hybrid_plus")


#: What an evaluation label can switch off in hybrid_plus: each recovery, and ``loop`` (the
#: closed visual loop of every stage, ``ControlConfig.visual_loop``).
ABLATIONS: tuple[str, ...] = (*RECOVERIES, "loop")


def parse_method_label(label: str) -> tuple[Method, tuple[str, ...]]:
    """(method, what is switched off) of an evaluation label: a method name, or hybrid_plus
    with ``-no_<part>`` suffixes, each part one of :data:`ABLATIONS`
    (``hybrid_plus-no_pushed_up``, ``hybrid_plus-no_loop``; ``-no_recovery`` for every
    recovery). Raises ConfigError naming the bad part."""
    name, *parts = label.split("-")
    if name not in METHODS:
        raise ConfigError(f"method {label!r}: {name!r} is not one of {METHODS}")
    off: list[str] = []
    for part in parts:
        rec = part.removeprefix("no_")
        if name != "hybrid_plus" or not part.startswith("no_"):
            raise ConfigError(f"method {label!r}: only hybrid_plus takes -no_<recovery> parts")
        if rec == "recovery":
            off.extend(RECOVERIES)
        elif rec in ABLATIONS:
            off.append(rec)
        else:
            raise ConfigError(
                f"method {label!r}: unknown recovery {rec!r}; known {RECOVERIES}, "
                "or -no_loop (the closed visual loop)"
            )
    return name, tuple(dict.fromkeys(off))  # type: ignore[return-value]


def config_for_label(label: str, base: PickingConfig) -> PickingConfig:
    """``base`` with the method, the recoveries and the visual loop of the label
    :func:`parse_method_label` reads."""
    method, off = parse_method_label(label)
    recovery = base.recovery.without(tuple(n for n in off if n in RECOVERIES))
    control = replace(base.control, visual_loop=False) if "loop" in off else base.control
    return replace(base, method=method, recovery=recovery, control=control)


def load_picking_config(path: str | Path) -> PickingConfig:
    """Read a runtime YAML (``configs/runtime.yaml``'s shape) into a :class:`PickingConfig`."""
    return load_yaml(PickingConfig, path)


def default_config_path() -> Path:
    """The bundled ``configs/runtime.yaml``."""
    return Path(__file__).resolve().parents[1] / "configs" / "runtime.yaml"
