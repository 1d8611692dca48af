"""Synthetic labelled data from the strawberry world: detection sets, re-ID crops, MOT sequences.

Output folder::

    OUT/detection/yolo/       YOLO txt (+ box_meta.json sidecar)   exact visible boxes from the
    OUT/detection/labelme/    labelme JSON                         segmentation render
    OUT/masks/<image>.png     16-bit instance masks (berry id + 1, 0 background), if asked
    OUT/reid/<identity>/...   one folder of crops per berry (strawpick.datasets.reid)
    OUT/mot/<seq>/            img1/000001.jpg, gt/gt.txt, seqinfo.ini (MOTChallenge, written
                              by strawpick.datasets.mot; MOT ids are berry id + 1)
    OUT/synth_config.yaml     the config that made it

Every box is the box of the berry's visible pixels in the segmentation render (pixel edges), with
its occlusion ratio (1 - visible pixels / projected outline pixels) in ``box_meta``; a box whose
visible fraction is under ``visibility_threshold`` is kept and marked ``visible: false``. A
berry with no visible pixel is not in the image and gets no box. The same seed gives the same
dataset: scenes, lighting, camera jitter and motions all come from ``seed``.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from tqdm import tqdm

from strawpick import CLASS_NAMES
from strawpick.config import check_range, save_yaml, spec
from strawpick.datasets import DetectionSet, Sample, write_dataset
from strawpick.datasets.mot import MotWriter
from strawpick.datasets.reid import IdentityWriter, identity_writer
from strawpick.runtime.control.kinematics import inverse
from strawpick.sim_eval import domain as dr
from strawpick.sim_eval.camera import BerryView, SimCamera, berry_views
from strawpick.sim_eval.rig import CameraConfig
from strawpick.sim_eval.robot import SimArm, SimClock, SimGripper
from strawpick.sim_eval.scenario import KINDS, ScenarioConfig, generate
from strawpick.sim_eval.world import World, WorldConfig


@dataclass(frozen=True)
class SynthConfig:
    images: int = spec(100, lo=0, hi=10_000_000, help="detection images")
    seed: int = spec(0, help="same seed, same dataset")
    frames_per_scene: int = spec(4, lo=1, hi=1000, help="images taken from one scene")
    visibility_threshold: float = spec(
        0.3, lo=0.0, hi=1.0, help="boxes less visible than this are marked, not dropped"
    )
    sequences: int = spec(2, lo=0, hi=100_000, help="MOT tracking sequences")
    sequence_frames: int = spec(45, lo=2, hi=100_000, help="frames per sequence")
    fps: float = spec(15.0, unit="Hz", lo=1.0, hi=120.0)
    reid: bool = spec(True, help="write the re-ID identity crops")
    reid_min_visibility: float = spec(0.6, lo=0.0, hi=1.0)
    reid_min_size: int = spec(12, unit="px", lo=1, hi=1000)
    masks: bool = spec(False, help="also write instance masks")
    camera_jitter: float = spec(0.015, unit="m", lo=0.0, hi=0.2)
    jpeg_quality: int = spec(95, lo=10, hi=100)
    domain: Literal["robot", "wide"] = spec(
        "robot",
        help="robot: the robot's own camera and LED panel; wide: domain randomisation for "
        "real photos (viewpoint, sun and shadows, backgrounds, berry texture, colour, blur, "
        "noise; strawpick.sim_eval.domain)",
    )
    domain_off: tuple[str, ...] = spec(
        (), help="wide-domain factors to switch off (ablations), e.g. background texture"
    )

    def __post_init__(self) -> None:
        check_range(self)
        dr.check_factors(self.domain_off)


@dataclass(frozen=True)
class Labelled:
    """One rendered frame with its ground truth. views: every berry with a visible pixel."""

    color: np.ndarray
    segmentation: np.ndarray
    views: tuple[BerryView, ...]


def _world(
    rng: np.random.Generator,
    kind: str,
    seed: int,
    jitter: float,
    draw: dr.Draw | None = None,
    drng: np.random.Generator | None = None,
) -> World:
    """A randomised scene: kind, clutter, leaves, lighting (from its seed), camera pose; with a
    wide-domain ``draw`` (and its own random stream ``drng``), the scene-level factors too."""
    cfg = ScenarioConfig(n_background=int(rng.integers(2, 9)), n_leaves=int(rng.integers(2, 9)))
    if draw is not None and drng is not None:
        cfg = dr.scenario_config(draw, drng, cfg)
    scn = generate(kind, seed, cfg)
    cam = CameraConfig()
    cam = replace(
        cam,
        position=tuple(np.add(cam.position, rng.normal(0, jitter, 3)).tolist()),
        look_at=tuple(np.add(cam.look_at, rng.normal(0, jitter, 3)).tolist()),
    )
    if draw is not None and drng is not None:
        scn, cam = dr.lighting(draw, drng, scn), dr.camera(draw, drng, cam)
    world = World(scn, WorldConfig(camera=cam, settle_s=0.6))
    for b in world.berry_ids:  # every berry starts swinging a little
        dof = world._free_dof[b]
        world.data.qvel[dof : dof + 2] = rng.normal(0.0, 0.04, 2)
    return world


def render_labelled(world: World, camera: SimCamera) -> Labelled:
    """The camera's frame (with sensor noise) and each visible berry's ground truth."""
    color = camera.grab().color
    seg = camera.render_segmentation()
    views = tuple(v for v in berry_views(world, seg, camera.intrinsics) if v.visible_pixels > 0)
    return Labelled(color, seg, views)


def _sample(image: str, frame: Labelled, threshold: float, scene: int) -> Sample:
    h, w = frame.segmentation.shape
    boxes = [v.visible_xyxy for v in frame.views]
    meta = tuple(
        {
            "occlusion": round(v.occlusion, 4),
            "visible": bool(1.0 - v.occlusion >= threshold),
            "track_id": int(v.berry),
            "scene": scene,
        }
        for v in frame.views
    )
    classes = [CLASS_NAMES.index(v.cls) for v in frame.views]
    return Sample(image, w, h, np.array(boxes, float).reshape(-1, 4), np.array(classes), meta)


def _write_image(path: Path, rgb: np.ndarray, quality: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality]):
        raise OSError(f"{path}: could not write the image")


def _mask_png(world: World, frame: Labelled) -> np.ndarray:
    """(H, W) uint16: berry id + 1 where its fruit is seen, 0 elsewhere."""
    out = np.zeros(frame.segmentation.shape, np.uint16)
    for b in world.berry_ids:
        out[frame.segmentation == world.model.geom(f"berry{b}_fruit").id] = b + 1
    return out


def _crops(
    writer: IdentityWriter | None, frame: Labelled, identity: str, index: int, cfg: SynthConfig
) -> None:
    if writer is None:
        return
    for v in frame.views:
        x1, y1, x2, y2 = (int(c) for c in np.asarray(v.visible_xyxy))
        if 1.0 - v.occlusion < cfg.reid_min_visibility or min(x2 - x1, y2 - y1) < cfg.reid_min_size:
            continue
        writer.add(f"{identity}_b{v.berry:02d}", index, frame.color[y1:y2, x1:x2])


def _scenes(cfg: SynthConfig) -> Iterator[tuple[int, np.random.Generator, str]]:
    n_scenes = -(-cfg.images // cfg.frames_per_scene)
    for scene in range(n_scenes):
        rng = np.random.default_rng([cfg.seed, 1, scene])
        yield scene, rng, KINDS[scene % len(KINDS)]


def _geom_ids(world: World) -> tuple[set[int], list[int]]:
    """The geom ids of the surroundings (tunnel, floor, gutter) and of every berry's fruit."""
    model = world.model
    names = {model.geom(i).name: i for i in range(model.ngeom)}
    surroundings = {names[n] for n in dr.SURROUNDINGS if n in names}
    return surroundings, [names[f"berry{b}_fruit"] for b in world.berry_ids]


def write_detection(
    cfg: SynthConfig, out: Path, writer: IdentityWriter | None, progress: bool = True
) -> DetectionSet:
    """Render ``cfg.images`` images into a staging folder and write them as YOLO and labelme."""
    staging = out / ".staging"
    samples: list[Sample] = []
    bar = tqdm(total=cfg.images, desc="synth images", unit="img", disable=not progress)
    wide = dr.Draw(cfg.domain, frozenset(cfg.domain_off)) if cfg.domain == "wide" else None
    for scene, rng, kind in _scenes(cfg):
        # the wide domain draws from its own stream, so that the robot-domain draws (scenes,
        # camera jitter, motions) are the same in both domains
        drng = np.random.default_rng([cfg.seed, 3, scene])
        world = _world(rng, kind, cfg.seed * 100_003 + scene, cfg.camera_jitter, wide, drng)
        camera = SimCamera(world, rng)
        surroundings, fruits = _geom_ids(world) if wide is not None else (set(), [])
        for f in range(min(cfg.frames_per_scene, cfg.images - len(samples))):
            world.run(float(rng.uniform(0.1, 0.5)))
            frame = render_labelled(world, camera)
            quality = None
            if wide is not None:  # image-space factors; boxes unchanged
                color, quality = dr.apply(
                    wide, drng, frame.color, frame.segmentation, surroundings, fruits
                )
                frame = replace(frame, color=color)
            image = f"images/{scene:05d}_{f:02d}.jpg"
            _write_image(staging / image, frame.color, quality or cfg.jpeg_quality)
            if cfg.masks:
                mask = out / "masks" / f"{scene:05d}_{f:02d}.png"
                mask.parent.mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(mask), _mask_png(world, frame))
            samples.append(_sample(image, frame, cfg.visibility_threshold, scene))
            _crops(writer, frame, f"s{scene:05d}", f, cfg)
            bar.update(1)
        camera.close()
    bar.close()
    ds = DetectionSet(staging, CLASS_NAMES, tuple(samples))
    for fmt in ("yolo", "labelme"):
        write_dataset(ds, out / "detection" / fmt, fmt)
    shutil.rmtree(staging)
    return DetectionSet(out / "detection" / "yolo", CLASS_NAMES, tuple(samples))


def _push_waypoints(world: World) -> list[np.ndarray]:
    """A closed-gripper push through the target's cluster and back: (3,) tip points, arm frame."""
    box = world.berry_box(world.scenario.target)
    c = box.center
    side = np.array([0.045, 0.0, 0.0])
    level = np.array([0.0, 0.0, 0.012])
    return [c + side - [0, 0, 0.08], c + side + level, c - side + level, c - side - [0, 0, 0.08]]


def write_sequence(cfg: SynthConfig, out: Path, index: int, writer: IdentityWriter | None) -> Path:
    """One MOTChallenge sequence: berries swinging and being pushed by the closed gripper."""
    rng = np.random.default_rng([cfg.seed, 2, index])
    kind = ("cluster", "swing", "central", "bottom")[index % 4]
    world = _world(rng, kind, cfg.seed * 100_003 + 50_000 + index, cfg.camera_jitter)
    camera, arm, clock = SimCamera(world, rng), SimArm(world), SimClock(world)
    SimGripper(world)
    name = f"sim-{index:04d}"
    waypoints = _push_waypoints(world)
    try:  # start below the cluster, so that the push happens during the sequence
        arm.move_joints(inverse(arm.cfg, waypoints.pop(0), near=arm.joints().q))
        while arm.is_moving() and clock.now() < 4.0:
            clock.sleep(0.05)
    except ValueError:
        waypoints.clear()
    intr = world.cfg.camera.intrinsics
    with MotWriter(out / "mot", name, cfg.fps, intr.width, intr.height) as mot:
        for frame_no in range(1, cfg.sequence_frames + 1):
            if not arm.is_moving() and waypoints:
                try:
                    arm.move_joints(inverse(arm.cfg, waypoints.pop(0), near=arm.joints().q), 0.4)
                except ValueError:
                    waypoints.clear()  # unreachable for this camera/scene: only the swing remains
            clock.sleep(1.0 / cfg.fps)
            frame = render_labelled(world, camera)
            mot.add_frame(
                frame.color,
                gt_ids=np.array([v.berry + 1 for v in frame.views], np.int64),
                gt_boxes_xyxy=np.array([v.visible_xyxy for v in frame.views]).reshape(-1, 4),
                gt_classes=np.array([CLASS_NAMES.index(v.cls) for v in frame.views], np.int64),
                gt_visibility=np.array([1.0 - v.occlusion for v in frame.views]),
            )
            _crops(writer, frame, f"q{index:04d}", frame_no, cfg)
    camera.close()
    return mot.seq_dir


def synthesise(cfg: SynthConfig, out: str | Path, progress: bool = True) -> dict[str, Any]:
    """Write the whole synthetic dataset into ``out`` (which must not exist or be empty);
    ``progress`` shows a bar per stage."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: output folder exists and is not empty; choose a new one")
    out.mkdir(parents=True, exist_ok=True)
    save_yaml(cfg, out / "synth_config.yaml")
    with identity_writer(out / "reid") as writer:
        active = writer if cfg.reid else None
        ds = write_detection(cfg, out, active, progress) if cfg.images else None
        seqs = [
            write_sequence(cfg, out, i, active)
            for i in tqdm(range(cfg.sequences), desc="synth sequences", disable=not progress)
        ]
        identities = len(writer.counts)
    if not cfg.reid:
        shutil.rmtree(out / "reid", ignore_errors=True)
    return {
        "images": len(ds.samples) if ds else 0,
        "boxes": sum(len(s.boxes_xyxy) for s in ds.samples) if ds else 0,
        "sequences": len(seqs),
        "identities": identities,
    }
