"""One simulated picking episode, and a whole suite evaluation.

:func:`run_episode` is the episode function the parallel runner maps over tasks:

    scenario (seeded) -> World -> SimArm / SimGripper / SimClock (+ SimCamera)
        -> perception (oracle from ground truth, or the ONNX loop on rendered frames)
        -> runtime state machine ``pick`` with the task's method
        -> ground-truth trace (:mod:`strawpick.sim_eval.recorder`) -> judged outcome

It depends only on its task, so a run gives identical records for any worker count and backend.
:func:`evaluate` runs a suite for several methods and writes the records, the report and the
figures.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from strawpick.config import save_yaml
from strawpick.runtime.control.stream import LatencyStream
from strawpick.runtime.hardware import Robot
from strawpick.runtime.picking_config import GripperConfig as PickGripper
from strawpick.runtime.picking_config import PickingConfig, config_for_label
from strawpick.runtime.planning.layers import layer_geometry, layer_of
from strawpick.runtime.safety import guarded_robot
from strawpick.sim_eval.judge import judge
from strawpick.sim_eval.oracle import OraclePerception, TrueBerry, image_boxes, visible_fractions
from strawpick.sim_eval.recorder import (
    EpisodeTimeout,
    Recorder,
    RecordingClock,
    RecordingGripper,
    RecordingPerception,
)
from strawpick.sim_eval.suites import EpisodeTask, SuiteConfig

if TYPE_CHECKING:  # the world imports MuJoCo: imported when an episode runs
    from strawpick.sim_eval.world import World

SCHEMA = 1


def _world(task: EpisodeTask, suite: SuiteConfig) -> World:
    from strawpick.sim_eval.disturbance import with_disturbances
    from strawpick.sim_eval.rig import robot_cameras
    from strawpick.sim_eval.scenario import generate, with_shake
    from strawpick.sim_eval.world import World, WorldConfig

    scenario = generate(task.kind, task.scene_seed, suite.scenario)
    if suite.shake_amplitude > 0:
        scenario = with_shake(scenario, suite.shake_amplitude, suite.shake_hz)
    # gusts and shake from the scene seed alone: every method meets the same ones
    scenario = with_disturbances(scenario, suite.disturbances, task.scene_seed)
    extra = robot_cameras(suite.cameras)[1:]  # none with one camera
    return World(scenario, WorldConfig(settle_s=suite.settle_s, extra_cameras=extra))


class _LazyCamera:
    """The simulated D435, created on its first use (the oracle never renders); ``index`` k > 0
    is the world's k-th extra camera, whose depth noise draws from ``(seed, k)``."""

    def __init__(self, world: World, seed: int, index: int = 0) -> None:
        self._world, self._seed, self._index = world, seed, index
        self._cam: Any = None

    def _camera(self) -> Any:
        if self._cam is None:
            from strawpick.sim_eval.camera import SimCamera

            seed = self._seed if self._index == 0 else [self._seed, self._index]
            self._cam = SimCamera(self._world, np.random.default_rng(seed), self._index)
        return self._cam

    @property
    def intrinsics(self) -> Any:
        cfg = self._world.cfg
        return (cfg.camera if self._index == 0 else cfg.extra_cameras[self._index - 1]).intrinsics

    def grab(self) -> Any:
        return self._camera().grab()

    def close(self) -> None:
        if self._cam is not None:
            self._cam.close()


def truth_fn(world: World, recorder: Recorder) -> Any:
    """Ground truth for the oracle: every uncut berry; those inside the gripper are hidden."""

    def truth() -> list[TrueBerry]:
        return [
            TrueBerry(b, world.berry_class(b), world.berry_box(b), recorder.inside(b))
            for b in world.berry_ids
            if not world.is_cut(b)
        ]

    return truth


def initial_layers(world: World, target: int, cfg: PickingConfig) -> dict[int, str | None]:
    """Each berry's RoI layer around the target at the start (the planner's own definition)."""
    t_box = world.berry_box(target)
    geom = layer_geometry(t_box, cfg.gripper, cfg.planner)
    return {b: layer_of(t_box, world.berry_box(b), geom) for b in world.berry_ids if b != target}


def initial_visibility(world: World) -> dict[int, float]:
    cam = world.cfg.camera
    truth = [
        TrueBerry(b, world.berry_class(b), world.berry_box(b))
        for b in world.berry_ids
        if not world.is_cut(b)
    ]
    boxes, depth, _ = image_boxes(truth, np.linalg.inv(cam.camera_to_arm), cam.intrinsics)
    vis, _ = visible_fractions(boxes, depth, cam.intrinsics)
    return {b.id: float(v) for b, v in zip(truth, vis, strict=True)}


def gripper_spheres(world: World) -> Any:
    """The gripper as the oracle's occluders: spheres of the open ring's outer radius at the
    ring and down its cavity (the body under the ring that hides and shades the berries)."""
    g = world.cfg.gripper

    def spheres() -> list[tuple[np.ndarray, float]]:
        tip, r = world.tip(), world.ring_radius() + g.finger_radius
        return [(tip - np.array([0.0, 0.0, dz]), r) for dz in (0.0, r, 2 * r, g.cavity_depth)]

    return spheres


def _perception(
    task: EpisodeTask, suite: SuiteConfig, world: World, robot: Robot, recorder: Recorder
) -> Any:
    """The episode's PerceptionSource, answering at once in simulation time (the oracle; the
    ONNX loop, whose compute is wall time): :func:`_setup` charges the latency."""
    rng = np.random.default_rng(task.noise_seed)
    cam, extra = world.cfg.camera, world.cfg.extra_cameras
    if task.perception == "oracle":
        return OraclePerception(
            truth_fn(world, recorder),
            robot.clock,
            cam.camera_to_arm,
            cam.intrinsics,
            suite.oracle,
            rng,
            charge_latency=False,
            occluders=gripper_spheres(world),
            extra_views=[(c.camera_to_arm, c.intrinsics) for c in extra],
        )
    from strawpick.runtime.bundle import perception_from_bundle  # the ONNX loop

    views = [
        (_LazyCamera(world, task.noise_seed, k + 1), c.camera_to_arm) for k, c in enumerate(extra)
    ]
    return perception_from_bundle(str(task.model), robot.camera, robot.camera_to_arm, views)


def acquire_target(
    perception: Any, world: World, target: int, oracle: bool, looks: int
) -> int | None:
    """Look up to ``looks`` times until the scene's target is seen; its track id, else None.

    The robot picks only berries it has detected (the paper's 109 attempts were all on detected
    targets), so a pick starts once perception has the target. Oracle track ids are berry ids;
    the model's tracker id is the ripe, tracked berry nearest the target's true centre (within
    the matching radius)."""
    from strawpick.sim_eval.recorder import MATCH_RADIUS

    if oracle:
        perception.set_target(target)
    for _ in range(looks):
        snap = perception.snapshot()
        if oracle:
            if snap.target is not None and not snap.target_stale:
                return target
            continue
        truth = world.berry_center(target)
        best, best_d = None, MATCH_RADIUS
        for b in snap.berries:
            d = float(np.linalg.norm(b.box.center - truth))
            if b.cls == "ripe" and b.track_id is not None and d < best_d:
                best, best_d = b.track_id, d
        if best is not None:
            return best
    return None


def p1_errors(world: World, snap: Any, planner_offset: float) -> list[dict[str, Any]]:
    """Fig. 12: for every berry of the first look, |P1 - true tip| (P1 = the perceived box's
    bottom centre, ``offset_push`` lower, as the planner would plan it for that berry)."""
    from strawpick.sim_eval.recorder import _nearest

    truth = {b: world.berry_center(b) for b in world.berry_ids}
    out = []
    for berry in snap.berries if snap is not None else ():
        g = _nearest(berry.box.center, truth)
        if g is None:
            continue
        verts = world.berry_vertices(g)
        tip = verts[np.argmin(verts[:, 2])]
        p1 = berry.box.bottom_center - np.array([0.0, 0.0, planner_offset])
        out.append(
            {
                "id": int(g),
                "cls": world.berry_class(g),
                "error": round(float(np.linalg.norm(p1 - tip)), 6),
            }
        )
    return out


def _detachment(world: World, rec: Recorder, target: int) -> tuple[bool, bool, tuple[int, ...]]:
    """(target cut, target held, other berries clamped) once the fingers have closed and cut.

    Another berry is clamped (the paper's "other peduncle clamped": its peduncle caught
    between the fingers with the target's) when the cutter cut it, when it is held by the
    gripper (:meth:`World.in_gripper`: in the cavity or between the fingers) or when its
    pedicel touches a finger at a point the fingers enclose (:meth:`World.clamped_pedicels`).
    A berry resting against the closed fingers' outside, or a pedicel leaning on them, is not
    clamped: the cut neither takes nor damages it."""
    pinched = world.clamped_pedicels()
    clamped = tuple(b for b in rec.others if world.is_cut(b) or world.in_gripper(b) or b in pinched)
    return world.is_cut(target), rec.inside(target), clamped


class _Slot:
    """The recorder of the pick in progress, for the wrappers built once per episode (a
    sequential episode has one recorder per pick)."""

    def __init__(self) -> None:
        self.rec: Recorder | None = None

    def __getattr__(self, name: str) -> Any:
        if self.rec is None:
            raise AttributeError(name)
        return getattr(self.rec, name)


@dataclass
class _Episode:
    """The live objects of one episode."""

    suite: SuiteConfig
    world: World
    target: int
    cfg: PickingConfig
    slot: _Slot
    robot: Robot
    source: Any
    perception: RecordingPerception

    @property
    def rec(self) -> Recorder:
        assert self.slot.rec is not None
        return self.slot.rec


def _new_pick(ep: _Episode, target: int) -> Recorder:
    """A fresh recorder for a pick of ``target`` from the world as it is now."""
    world = ep.world
    rec = Recorder(
        world,
        target,
        initial_layers(world, target, ep.cfg),
        initial_visibility(world),
        max_time=world.time + ep.suite.max_episode_s,
    )
    rec.others = [b for b in rec.others if not world.is_cut(b)]  # picked before: in the punnet
    ep.slot.rec = rec
    ep.target = target
    ep.perception.first = None
    return rec


def _setup(task: EpisodeTask, frames: list[np.ndarray] | None = None) -> _Episode:
    from strawpick.sim_eval.robot import SimArm, SimClock, SimGripper

    suite = task.suite
    world = _world(task, suite)
    target = int(world.scenario.target)
    # the task's method label: a method, or hybrid_plus with recoveries off (an ablation)
    cfg = config_for_label(
        task.method,
        PickingConfig(gripper=PickGripper(r_gri=world.cfg.gripper.r_gri), scara=world.cfg.scara),
    )
    slot = _Slot()
    rec = cast(Recorder, slot)  # the wrappers see the recorder of the pick in progress
    camera = _LazyCamera(world, task.noise_seed)
    robot = Robot(
        SimArm(world),
        RecordingGripper(SimGripper(world), rec),
        camera,
        RecordingClock(SimClock(world), rec),
        world.cfg.camera.camera_to_arm,
    )
    robot = guarded_robot(robot, cfg.scara, cfg.control.dt)  # as every driver, behind the guard
    source = _perception(task, suite, world, robot, rec)
    # looks beside the control loop, each released the loop's latency after its grab in
    # simulation time (the same for the oracle and the model: episodes do not depend on the
    # host's speed), while the arm runs its last command
    stream = LatencyStream(source, robot.clock, suite.oracle.latency, cfg.control.dt)
    perception = RecordingPerception(stream, rec, camera, frames)
    ep = _Episode(suite, world, target, cfg, slot, robot, source, perception)
    _new_pick(ep, target)
    return ep


def _pick(ep: _Episode, track_id: int | None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run the state machine; (the robot's account, its plans)."""
    from strawpick.runtime.control.state_machine import pick

    if track_id is None:
        ep.rec.events.append("target_not_detected")
        return {"outcome": "target_not_detected"}, []
    try:
        result = pick(ep.robot, ep.perception, track_id, ep.cfg)
    except EpisodeTimeout as exc:
        ep.rec.events.append("episode_timeout")
        return {"outcome": "episode_timeout", "reason": str(exc)}, []
    ep.rec.events.extend([result.outcome, *(e["name"] for e in result.events)])
    # the time of the detach command, which the judge's stage-3 checkpoint is taken at
    ep.rec.cut_at = next((e["t"] for e in reversed(result.events) if e["name"] == "cut"), None)
    keep = ("outcome", "stage", "reason", "rounds", "duration_s", "recoveries")
    return {k: v for k, v in result.to_dict().items() if k in keep}, result.plans


def _target_p1_error(ep: _Episode, plans: list[dict[str, Any]]) -> float | None:
    """|planned P1 - true tip| of the target from its stage-1 plan (P1,l raised back to P1)."""
    stage1 = next((p for p in plans if p.get("stage") == "stage1"), None)
    if stage1 is None or stage1.get("P1") is None:
        return None
    lift = ep.cfg.planner.low_offset if stage1.get("mode") in ("direct", "isolated") else 0.0
    return float(np.linalg.norm(np.add(stage1["P1"], [0, 0, lift]) - ep.rec.start_tip))


def _judged_pick(ep: _Episode, oracle: bool) -> dict[str, Any]:
    """Acquire ``ep.target``, pick it, judge it: the per-pick part of a record."""
    world, rec = ep.world, ep.rec
    track_id = acquire_target(ep.perception, world, ep.target, oracle, ep.suite.acquire_looks)
    t0 = world.time  # the cycle time of a pick starts once its target is selected
    pick_info, plans = _pick(ep, track_id)
    t_end = world.time
    world.run(0.5)  # let a detached berry settle in the gripper (or fall)
    cut, held, clamped = _detachment(world, rec, ep.target)
    calib = float(getattr(ep.source, "calibration_error", 0.0))
    trace = rec.finish(cut, held, clamped, calib, t0, t_end, rec.cut_at)
    outcome = judge(trace, ep.suite.judge)
    return {
        "outcome": outcome.to_json(),
        "pick": pick_info,
        "trace": trace.to_json(),
        "p1_errors": p1_errors(world, ep.perception.first, ep.cfg.planner.offset_push),
        "target_p1_error": _target_p1_error(ep, plans),
        "trajectory": rec.trajectory,
        "target_start": [float(v) for v in rec.start_tip],
    }


def plant_targets(world: World, target: int, radius: float) -> list[int]:
    """The ripe berries of the target's plant, in picking order: the scene's target, then the
    others within ``radius`` (horizontal, of the target's centre) nearest first."""
    c = world.berry_center(target)[:2]
    near = [
        (float(np.hypot(*(world.berry_center(b)[:2] - c))), b)
        for b in world.berry_ids
        if b != target and world.berry_class(b) == "ripe" and not world.is_cut(b)
    ]
    return [target] + [b for d, b in sorted(near) if d <= radius]


def _to_punnet(world: World) -> None:
    """Every cut berry leaves the scene (the robot drops what it picked into a punnet): moved
    to rest on the floor 2 m along the row, out of every view and every path."""
    import mujoco

    m, d = world.model, world.data
    for k, b in enumerate(b for b in world.berry_ids if world.is_cut(b)):
        j = m.joint(f"berry{b}").id
        q, v = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
        d.qpos[q : q + 7] = [2.0 + 0.1 * k, 0.0, 0.05, 1.0, 0.0, 0.0, 0.0]
        d.qvel[v : v + 6] = 0.0
    mujoco.mj_forward(m, d)


def _unstable(world: World) -> bool:
    """MuJoCo met a bad acceleration (and reset the data): the world is no longer the scene."""
    import mujoco

    return bool(world.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0)


def _between_picks(ep: _Episode) -> None:
    """What the robot does after a pick: what it cut goes into the punnet (the fingers open
    over it, releasing anything they hold), then it goes home, straight down first."""
    from strawpick.runtime.control.state_machine import go_home

    world, robot, c = ep.world, ep.robot, ep.cfg.control
    _to_punnet(world)
    robot.gripper.open()
    t0 = robot.clock.now()
    robot.clock.sleep(c.dt)
    while robot.gripper.state().busy and robot.clock.now() - t0 < c.gripper_timeout:
        robot.clock.sleep(c.dt)
    go_home(robot, ep.cfg, np.asarray(world.cfg.home_q, dtype=np.float64))


def _sequential(
    ep: _Episode, oracle: bool, header: dict[str, Any]
) -> tuple[list[dict[str, Any]], str | None]:
    """Pick every ripe berry of the plant in turn, each from whatever motion the previous pick
    left: no reset, no settling between picks. (the picks' records, why the sequence stopped
    early or None)."""
    world = ep.world
    picks: list[dict[str, Any]] = []
    order = plant_targets(world, ep.target, ep.suite.plant_radius)[: ep.suite.picks_per_plant]
    for k, target in enumerate(order):
        if world.is_cut(target):
            continue  # cut by an earlier pick's mistake: nothing left to pick
        if k:
            _new_pick(ep, target)
        record = {**header, "id": f"{header['id']}/{k}", "pick_index": k, "target": target}
        record.update(_judged_pick(ep, oracle))
        if _unstable(world):  # the physics failed during this pick: its judgement is void
            return picks, f"physics unstable during pick {k}"
        picks.append(record)
        if k + 1 < len(order):
            try:
                _between_picks(ep)
            except EpisodeTimeout:
                return picks, f"timeout after pick {k}"
            if _unstable(world):
                return picks, f"physics unstable after pick {k}"
    return picks, None


def run_episode(task: EpisodeTask, frames: list[np.ndarray] | None = None) -> dict[str, Any]:
    """Run and judge one episode; see the module docstring. Returns a JSON-ready record.

    A sequential suite (``picks_per_plant`` > 1) returns one record whose ``picks`` hold a
    record per pick (``pick_index``, ``target``), each judged as a single pick is;
    :func:`~strawpick.sim_eval.report.flatten_picks` turns them into ordinary records. With
    ``frames`` (a list) every snapshot's colour image is appended to it (episode videos)."""
    wall = time.perf_counter()
    ep = _setup(task, frames)
    oracle = task.perception == "oracle"
    header = {
        "schema": SCHEMA,
        "id": task.id,
        "suite": ep.suite.name,
        "method": task.method,
        "perception": task.perception,
        "index": task.index,
        "kind": task.kind,
        "scene_seed": task.scene_seed,
    }
    if ep.suite.picks_per_plant > 1:
        picks, stopped = _sequential(ep, oracle, header)
        return {
            **header,
            "picks": picks,
            "stopped": stopped,
            "error": None,
            "wall_s": round(time.perf_counter() - wall, 3),
        }
    return {
        **header,
        **_judged_pick(ep, oracle),
        "error": None,
        "wall_s": round(time.perf_counter() - wall, 3),
    }


@dataclass(frozen=True)
class Evaluation:
    out_dir: Path
    records: list[dict[str, Any]]
    report: dict[str, Any]
    markdown: str
    crashed: int


def evaluate(
    suite_name: str | Path,
    methods: Sequence[str],
    perception: str,
    out_dir: str | Path,
    *,
    episodes: int | None = None,
    workers: int = 1,
    backend: str = "local",
    model: str | None = None,
    figures: bool = True,
    video: int = 0,
    progress: bool = True,
    cameras: int | None = None,
) -> Evaluation:
    """Run (or resume) a suite for ``methods``; write episodes.jsonl, report.{json,md},
    config.yaml and the figures into ``out_dir``. cameras: the robot's cameras (1 or 2) in
    place of the suite's ``cameras``."""
    from strawpick.sim_eval.parallel import run_tasks
    from strawpick.sim_eval.report import flatten_picks, render_markdown, write_report
    from strawpick.sim_eval.suites import episode_tasks, load_suite

    suite = load_suite(suite_name)
    if cameras is not None:
        suite = replace(suite, cameras=cameras)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = episode_tasks(suite, tuple(methods), perception, episodes, model)
    save_yaml(suite, out / "config.yaml")
    records = run_tasks(
        run_episode,
        tasks,
        out / "episodes.jsonl",
        workers=workers,
        backend=backend,
        progress=progress,
        desc=f"{suite.name}",
    )
    meta = {
        "suite": suite.name,
        "perception": perception,
        "methods": list(methods),
        "episodes_per_method": episodes or suite.episodes,
        "seed": suite.seed,
    }
    if suite.cameras != 1:  # a one-camera report stays as it was
        meta["cameras"] = suite.cameras
    report = write_report(records, meta, out)
    if figures:
        from strawpick.sim_eval.plots import write_figures

        write_figures(flatten_picks(records), report, out)
    if video:
        write_videos(tasks[:video], out)
    crashed = sum(1 for r in records if r.get("error") is not None)
    return Evaluation(out, records, report, render_markdown(report), crashed)


def write_videos(tasks: Sequence[EpisodeTask], out_dir: Path) -> list[Path]:
    """Re-run ``tasks`` with the camera recording every snapshot's frame; one GIF each."""
    from strawpick.sim_eval.plots import write_video

    paths = []
    for task in tasks:
        frames: list[np.ndarray] = []
        try:
            run_episode(task, frames)
        except Exception:
            traceback.print_exc()
        if frames:
            name = task.id.replace("/", "_")
            paths.append(write_video(frames, out_dir / f"episode_{name}.gif"))
    return paths
