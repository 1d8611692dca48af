"""Named, seeded evaluation suites: which scenes, how many, with what perception model.

A suite is a YAML file in ``configs/suites/`` read into a :class:`SuiteConfig`. Episode ``i`` of a
suite draws its scenario kind from the suite's ``mix`` and its scenario and perception seeds from
``(seed, i)`` alone, so every method sees the same scenes and a run gives the same episodes for
any worker count. :func:`episode_tasks` turns a suite and a list of methods into the typed tasks
(:class:`EpisodeTask`) that :mod:`strawpick.sim_eval.parallel` runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from strawpick.config import ConfigError, check_range, load_yaml, spec, to_mapping
from strawpick.runtime.picking_config import METHODS, parse_method_label
from strawpick.sim_eval.disturbance import DisturbanceConfig
from strawpick.sim_eval.judge import JudgeConfig
from strawpick.sim_eval.scenario import KINDS, ScenarioConfig

PERCEPTIONS: tuple[str, ...] = ("oracle", "model")


@dataclass(frozen=True)
class OracleConfig:
    """The oracle perception's error model (metres, seconds).

    Ground-truth boxes are projected into the camera; a berry is missed with probability
    ``miss_rate + occlusion_miss * (1 - visible)`` and never seen below ``min_visible``;
    its centre gets Gaussian noise (``position_noise`` across the image, ``depth_noise`` along
    the optical axis at 0.3 m, growing with the square of the distance), a partly occluded berry
    has its depth pulled towards its occluder by ``occlusion_bias`` x the hidden fraction (how
    front obstacles spoil the mean depth), and each snapshot shows the world ``latency`` seconds
    before it is returned (the paper's loop runs near 9 FPS). The camera -> arm extrinsic the
    runtime uses is the true one perturbed by ``calibration_error`` (translation std) and
    ``calibration_rot`` (rotation std, rad) drawn once per episode. Scene-dependent errors
    (see :mod:`strawpick.sim_eval.oracle`): the gripper hides and shades what it covers, a
    shaded ripe berry is read unripe with probability ``shadow_flip`` x the shaded fraction,
    and two ripe berries that begin to overlap (image IoU >= ``switch_iou``) swap identities
    with probability ``id_switch``.
    """

    position_noise: float = spec(0.0015, unit="m", lo=0.0, hi=0.05)
    depth_noise: float = spec(0.0015, unit="m", lo=0.0, hi=0.05, help="std at 0.3 m")
    size_noise: float = spec(0.05, lo=0.0, hi=0.5, help="relative std of the box size")
    miss_rate: float = spec(0.03, lo=0.0, hi=1.0)
    occlusion_miss: float = spec(0.6, lo=0.0, hi=1.0)
    min_visible: float = spec(0.25, lo=0.0, hi=1.0)
    occlusion_bias: float = spec(0.5, lo=0.0, hi=1.0)
    latency: float = spec(0.11, unit="s", lo=0.0, hi=2.0)
    calibration_error: float = spec(0.002, unit="m", lo=0.0, hi=0.05)
    calibration_rot: float = spec(0.004, unit="rad", lo=0.0, hi=0.2)
    class_flip: float = spec(0.0, lo=0.0, hi=1.0, help="ripe <-> unripe confusion rate")
    shadow_flip: float = spec(
        0.3, lo=0.0, hi=1.0, help="ripe read unripe, x the fraction the gripper shades"
    )
    id_switch: float = spec(0.1, lo=0.0, hi=1.0, help="identity swap when two ripe berries cross")
    switch_iou: float = spec(0.3, lo=0.0, hi=1.0, help="image-box IoU at which they cross")

    def __post_init__(self) -> None:
        check_range(self)


@dataclass(frozen=True)
class SuiteConfig:
    """One suite. mix: scenario kind -> weight. max_episode_s: simulation-time cap."""

    name: str = "unnamed"
    seed: int = 0
    episodes: int = spec(20, lo=1, hi=1_000_000)
    mix: dict[str, float] = field(default_factory=lambda: {"cluster": 1.0})
    methods: tuple[str, ...] = METHODS
    perception: str = "oracle"
    max_episode_s: float = spec(40.0, unit="s", lo=1.0, hi=600.0)
    settle_s: float = spec(1.5, unit="s", lo=0.0, hi=30.0, help="physics before the pick")
    acquire_looks: int = spec(5, lo=1, hi=100, help="looks to find the target before picking")
    shake_amplitude: float = spec(0.0, unit="m", lo=0.0, hi=0.05)
    shake_hz: float = spec(0.0, unit="Hz", lo=0.0, hi=20.0)
    picks_per_plant: int = spec(
        1, lo=1, hi=20, help="> 1: sequential, every ripe berry of the plant in turn, no reset"
    )
    plant_radius: float = spec(0.1, unit="m", lo=0.0, hi=1.0, help="sequential: the plant")
    render: bool = False  # oracle: render camera frames anyway (videos); model always renders
    cameras: int = spec(
        1, lo=1, hi=2, help="the robot's cameras: 2 adds sim_eval.rig.second_camera, fused"
    )
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    oracle: OracleConfig = field(default_factory=OracleConfig)
    disturbances: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    judge: JudgeConfig = field(default_factory=JudgeConfig)

    def __post_init__(self) -> None:
        check_range(self)
        if not self.mix or any(k not in KINDS for k in self.mix):
            raise ConfigError(f"SuiteConfig.mix: kinds must be among {KINDS}, got {self.mix}")
        if any(w < 0 for w in self.mix.values()) or sum(self.mix.values()) <= 0:
            raise ConfigError(f"SuiteConfig.mix: weights must be >= 0, not all 0: {self.mix}")
        for m in self.methods:
            try:
                parse_method_label(m)  # a method, or hybrid_plus with recoveries off
            except ConfigError as exc:
                raise ConfigError(f"SuiteConfig.methods: {exc}") from None
        if self.perception not in PERCEPTIONS:
            raise ConfigError(f"SuiteConfig.perception: {self.perception!r} not in {PERCEPTIONS}")


def suites_dir() -> Path:
    """The bundled ``configs/suites/`` folder."""
    return Path(__file__).resolve().parents[1] / "configs" / "suites"


def available_suites() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in suites_dir().glob("*.yaml")))


def load_suite(name_or_path: str | Path) -> SuiteConfig:
    """A suite by name (``smoke``) or by YAML path; an unknown name lists the known ones."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = suites_dir() / f"{name_or_path}.yaml"
        if not path.exists():
            raise ConfigError(
                f"suite {name_or_path!r} not found; known: {', '.join(available_suites())}"
            )
    return load_yaml(SuiteConfig, path)


def episode_kind(suite: SuiteConfig, index: int) -> str:
    """The scenario kind of episode ``index``: stratified by the mix's weights, shuffled by the
    suite seed (so a run of N episodes holds each kind in proportion, not by luck)."""
    kinds = sorted(suite.mix)
    weights = np.array([suite.mix[k] for k in kinds], dtype=np.float64)
    weights /= weights.sum()
    block = 1000
    counts = np.floor(weights * block).astype(int)
    counts[np.argmax(weights)] += block - counts.sum()
    order = np.repeat(np.arange(len(kinds)), counts)
    # a low-discrepancy walk over the block keeps any prefix of episodes close to the mix
    position = (index * 0.6180339887498949 + (suite.seed % 997) / 997.0) % 1.0
    return kinds[int(order[int(position * block)])]


def episode_seed(suite: SuiteConfig, index: int, stream: int) -> int:
    """A 31-bit seed for episode ``index``; stream 0 the scene, 1 the perception noise."""
    return int(np.random.default_rng([suite.seed, index, stream]).integers(0, 2**31 - 1))


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run: what :func:`~strawpick.sim_eval.runner.run_episode` needs and
    nothing else (so a record depends on its task alone, for any worker count and backend).

    id: ``suite/perception/method/index``, unique in a run; suite: the suite as run; index: the
    episode's place in the suite; kind, scene_seed, noise_seed: from ``(suite.seed, index)``
    (:func:`episode_kind`, :func:`episode_seed`); model: the ONNX bundle for ``perception``
    "model". Frozen and picklable: it travels to worker processes and Ray as it is."""

    id: str
    suite: SuiteConfig
    method: str
    perception: str
    index: int
    kind: str
    scene_seed: int
    noise_seed: int
    model: str | None = None

    def __post_init__(self) -> None:
        try:
            parse_method_label(self.method)
        except ConfigError as exc:
            raise ConfigError(f"EpisodeTask {self.id}: {exc}") from None
        if self.perception not in PERCEPTIONS:
            raise ConfigError(
                f"EpisodeTask {self.id}: perception {self.perception!r} not in {PERCEPTIONS}"
            )
        if self.perception == "model" and not self.model:
            raise ConfigError(f"EpisodeTask {self.id}: perception 'model' needs a model bundle")

    def to_json(self) -> dict[str, Any]:
        """Plain data (the suite as its mapping), for an error record."""
        return {
            "id": self.id,
            "suite": to_mapping(self.suite),
            "method": self.method,
            "perception": self.perception,
            "index": self.index,
            "kind": self.kind,
            "scene_seed": self.scene_seed,
            "noise_seed": self.noise_seed,
            "model": self.model,
        }


def episode_tasks(
    suite: SuiteConfig,
    methods: tuple[str, ...] | list[str],
    perception: str,
    episodes: int | None = None,
    model: str | None = None,
) -> list[EpisodeTask]:
    """The tasks of a run: every episode for every method, scenes shared."""
    n = episodes if episodes is not None else suite.episodes
    tasks = []
    for i in range(n):
        kind, scene, noise = (
            episode_kind(suite, i),
            episode_seed(suite, i, 0),
            episode_seed(suite, i, 1),
        )
        for m in methods:
            tasks.append(
                EpisodeTask(
                    id=f"{suite.name}/{perception}/{m}/{i:05d}",
                    suite=suite,
                    method=m,
                    perception=perception,
                    index=i,
                    kind=kind,
                    scene_seed=scene,
                    noise_seed=noise,
                    model=None if model is None else str(model),
                )
            )
    return tasks
