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

import os
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from strawpick.config import from_mapping, save_yaml
from strawpick.runtime.hardware import Robot
from strawpick.runtime.picking_config import GripperConfig as PickGripper
from strawpick.runtime.picking_config import PickingConfig
from strawpick.runtime.planning.layers import layer_geometry, layer_of
from strawpick.sim_eval.judge import judge
from strawpick.sim_eval.oracle import OraclePerception, TrueBerry, image_boxes, visible_fractions
from strawpick.sim_eval.recorder import (
    EpisodeTimeout,
    Recorder,
    RecordingClock,
    RecordingGripper,
    RecordingPerception,
)
from strawpick.sim_eval.suites import SuiteConfig

SCHEMA = 1


def _world(task: Mapping[str, Any], suite: SuiteConfig) -> Any:
    from strawpick.sim_eval.scenario import generate, with_shake
    from strawpick.sim_eval.world import World, WorldConfig

    scenario = generate(task["kind"], int(task["scene_seed"]), suite.scenario)
    if suite.shake_amplitude > 0:
        scenario = with_shake(scenario, suite.shake_amplitude, suite.shake_hz)
    return World(scenario, WorldConfig(settle_s=suite.settle_s))


class _LazyCamera:
    """The simulated D435, created on its first use (the oracle never renders)."""

    def __init__(self, world: Any, seed: int) -> None:
        self._world, self._seed = world, seed
        self._cam: Any = None

    def _camera(self) -> Any:
        if self._cam is None:
            from strawpick.sim_eval.camera import SimCamera

            self._cam = SimCamera(self._world, np.random.default_rng(self._seed))
        return self._cam

    @property
    def intrinsics(self) -> Any:
        return self._world.cfg.camera.intrinsics

    def grab(self) -> Any:
        return self._camera().grab()

    def close(self) -> None:
        if self._cam is not None:
            self._cam.close()


def truth_fn(world: Any, recorder: Recorder) -> Any:
    """Ground truth for the oracle: every uncut berry; those inside the gripper are hidden."""

    def truth() -> list[TrueBerry]:
        return [
            TrueBerry(b, world.berry_class(b), world.berry_box(b), recorder.inside(b))
            for b in world.berry_ids
            if not world.is_cut(b)
        ]

    return truth


def initial_layers(world: Any, target: int, cfg: PickingConfig) -> dict[int, str | None]:
    """Each berry's RoI layer around the target at the start (the planner's own definition)."""
    t_box = world.berry_box(target)
    geom = layer_geometry(t_box, cfg.gripper, cfg.planner)
    return {b: layer_of(t_box, world.berry_box(b), geom) for b in world.berry_ids if b != target}


def initial_visibility(world: Any) -> dict[int, float]:
    cam = world.cfg.camera
    truth = [TrueBerry(b, world.berry_class(b), world.berry_box(b)) for b in world.berry_ids]
    boxes, depth, _ = image_boxes(truth, np.linalg.inv(cam.camera_to_arm), cam.intrinsics)
    vis, _ = visible_fractions(boxes, depth, cam.intrinsics)
    return {b.id: float(v) for b, v in zip(truth, vis, strict=True)}


def _perception(
    task: Mapping[str, Any], suite: SuiteConfig, world: Any, robot: Robot, recorder: Recorder
) -> Any:
    rng = np.random.default_rng(int(task["noise_seed"]))
    if task["perception"] == "oracle":
        cam = world.cfg.camera
        return OraclePerception(
            truth_fn(world, recorder),
            robot.clock,
            cam.camera_to_arm,
            cam.intrinsics,
            suite.oracle,
            rng,
        )
    from strawpick.runtime.perception import perception_from_bundle  # the ONNX loop

    return perception_from_bundle(task["model"], robot.camera, robot.camera_to_arm, robot.clock)


def p1_errors(world: Any, snap: Any, planner_offset: float) -> list[dict[str, Any]]:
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


def _detachment(world: Any, rec: Recorder, target: int) -> tuple[bool, bool, tuple[int, ...]]:
    clamped = tuple(b for b in rec.others if world.is_cut(b) or rec.inside(b))
    return world.is_cut(target), rec.inside(target), clamped


def run_episode(task: Mapping[str, Any]) -> dict[str, Any]:
    """Run and judge one episode; see the module docstring. Returns a JSON-ready record."""
    from strawpick.runtime.control.state_machine import pick
    from strawpick.sim_eval.robot import SimArm, SimClock, SimGripper

    wall = time.perf_counter()
    suite = from_mapping(SuiteConfig, task["suite"], source=f"task {task['id']}")
    world = _world(task, suite)
    target = int(world.scenario.target)
    cfg = PickingConfig(
        method=task["method"],
        gripper=PickGripper(r_gri=world.cfg.gripper.r_gri),
        scara=world.cfg.scara,
    )
    rec = Recorder(
        world,
        target,
        initial_layers(world, target, cfg),
        initial_visibility(world),
        max_time=world.time + suite.max_episode_s,
    )
    clock = RecordingClock(SimClock(world), rec)
    camera = _LazyCamera(world, int(task["noise_seed"]))
    robot = Robot(
        SimArm(world),
        RecordingGripper(SimGripper(world), rec),
        camera,
        clock,
        world.cfg.camera.camera_to_arm,
    )
    source = _perception(task, suite, world, robot, rec)
    perception = RecordingPerception(source, rec, camera, task.get("_frames"))
    t0 = world.time
    pick_info: dict[str, Any] = {}
    try:
        result = pick(robot, perception, target, cfg)
        pick_info = {
            k: v
            for k, v in result.to_dict().items()
            if k in ("outcome", "stage", "reason", "rounds", "duration_s")
        }
        rec.events.extend([result.outcome, *(e["name"] for e in result.events)])
        plans = result.plans
    except EpisodeTimeout as exc:
        rec.events.append("episode_timeout")
        pick_info = {"outcome": "episode_timeout", "reason": str(exc)}
        plans = []
    t_end = world.time
    world.run(0.5)  # let a detached berry settle in the gripper (or fall)
    cut, held, clamped = _detachment(world, rec, target)
    calib = float(getattr(source, "calibration_error", 0.0))
    trace = rec.finish(cut, held, clamped, calib, t0, t_end)
    outcome = judge(trace, suite.judge)
    errors = p1_errors(world, perception.first, cfg.planner.offset_push)
    stage1 = next((p for p in plans if p.get("stage") == "stage1"), None)
    target_p1 = None
    if stage1 is not None and stage1.get("P1") is not None:
        lift = cfg.planner.low_offset if stage1.get("mode") in ("direct", "isolated") else 0.0
        target_p1 = float(np.linalg.norm(np.add(stage1["P1"], [0, 0, lift]) - rec.start_tip))
    return {
        "schema": SCHEMA,
        "id": task["id"],
        "suite": suite.name,
        "method": task["method"],
        "perception": task["perception"],
        "index": task["index"],
        "kind": task["kind"],
        "scene_seed": task["scene_seed"],
        "outcome": outcome.to_json(),
        "pick": pick_info,
        "trace": trace.to_json(),
        "p1_errors": errors,
        "target_p1_error": target_p1,
        "trajectory": rec.trajectory,
        "target_start": [float(v) for v in rec.start_tip],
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
) -> Evaluation:
    """Run (or resume) a suite for ``methods``; write episodes.jsonl, report.{json,md},
    config.yaml and the figures into ``out_dir``."""
    from strawpick.sim_eval.parallel import run_tasks
    from strawpick.sim_eval.report import render_markdown, write_report
    from strawpick.sim_eval.suites import episode_tasks, load_suite

    os.environ.setdefault("MUJOCO_GL", "egl")
    suite = load_suite(suite_name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    extra = {"model": str(model)} if model else None
    tasks = episode_tasks(suite, tuple(methods), perception, episodes, extra)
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
    report = write_report(records, meta, out)
    if figures:
        from strawpick.sim_eval.plots import write_figures

        write_figures(records, report, out)
    if video:
        write_videos(tasks[:video], out)
    crashed = sum(1 for r in records if r.get("error") is not None)
    return Evaluation(out, records, report, render_markdown(report), crashed)


def write_videos(tasks: Sequence[Mapping[str, Any]], out_dir: Path) -> list[Path]:
    """Re-run ``tasks`` with the camera recording every snapshot's frame; one GIF each."""
    from strawpick.sim_eval.plots import write_video

    paths = []
    for task in tasks:
        frames: list[np.ndarray] = []
        try:
            run_episode({**task, "_frames": frames})
        except Exception:
            traceback.print_exc()
        if frames:
            name = str(task["id"]).replace("/", "_")
            paths.append(write_video(frames, out_dir / f"episode_{name}.gif"))
    return paths
