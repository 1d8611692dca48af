"""``strawpick perceive``: the perception loop on a RealSense, a recording or the simulator.

    strawpick perceive --source realsense | recording DIR | sim [--bundle DIR | --model M.onnx]
                       [--descriptor D.onnx] [--calibration C.yaml] [--show | --out DIR]
                       [--second-source KIND ... [--second-calibration C2.yaml]]

Writes annotated frames (boxes, track ids, arm-frame positions) and ``snapshots.jsonl`` (one
snapshot per frame) under ``--out``; ``--show`` opens a window instead (needs an OpenCV build
with GUI support). Cameras come from the CLI's source table (:data:`strawpick.cli.CAMERA_SOURCES`):
the simulator's is provided by ``strawpick.sim_eval`` and imported only for ``--source sim``;
this module never imports the simulator.

``--second-source`` adds the robot's second camera, from the same table (a second recording,
or ``sim`` with the first's scenario and seed: the same world's second camera); its views are
fused with the first's (:mod:`strawpick.runtime.fusion`). Its extrinsic comes from the
bundle's calibration (``extra_cameras``), ``--second-calibration`` with ``--model``, or the
simulator. The annotated frames are the first camera's; ``--record`` records the first.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np

from strawpick.cli import CAMERA_SOURCES, Command, load_target
from strawpick.config import load_yaml
from strawpick.errors import UsageError
from strawpick.runtime.annotate import annotate
from strawpick.runtime.hardware import CameraSource, OpenedCamera
from strawpick.runtime.snapshot_log import snapshot_line


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--source",
        nargs="+",
        required=True,
        metavar="KIND",
        help="realsense | recording DIR | sim [KIND [SEED]]",
    )
    parser.add_argument("--bundle", type=Path, help="a deployment bundle (strawpick export bundle)")
    parser.add_argument(
        "--model", type=Path, help="a detector ONNX file (default: the shipped models/zoo model)"
    )
    parser.add_argument(
        "--descriptor",
        type=Path,
        help="an appearance model ONNX file: a crop descriptor or an embedding head of the "
        "detector (default with the shipped detector: its shipped embedding head)",
    )
    parser.add_argument("--calibration", type=Path, help="camera -> arm YAML (with --model)")
    parser.add_argument(
        "--second-source",
        nargs="+",
        metavar="KIND",
        help="a second camera, as --source (its views fused with the first's)",
    )
    parser.add_argument(
        "--second-calibration",
        type=Path,
        help="the second camera's camera -> arm YAML (with --model and --second-source)",
    )
    parser.add_argument("--config", type=Path, help="perception YAML (with --model)")
    parser.add_argument("--target", type=int, help="track id to follow as the target")
    parser.add_argument("--frames", type=int, default=0, help="stop after N frames (0: all)")
    parser.add_argument("--record", type=Path, help="also record the session into this folder")
    view = parser.add_mutually_exclusive_group()
    view.add_argument("--show", action="store_true", help="show annotated frames in a window")
    view.add_argument("--out", type=Path, help="write annotated frames and snapshots.jsonl")


def _camera(source: list[str]) -> OpenedCamera:
    """The camera for ``--source`` (:data:`strawpick.cli.CAMERA_SOURCES`) and, for the
    simulator, its true extrinsic."""
    kind = source[0]
    entry = next((s for s in CAMERA_SOURCES if s.name == kind), None)
    if entry is None:
        names = ", ".join(s.name for s in CAMERA_SOURCES)
        raise UsageError(f"unknown --source {kind!r} ({names})")
    open_camera = cast(
        CameraSource, load_target(entry.target, "perceive --source " + kind, entry.extra)
    )
    return open_camera(source[1:])


def _loop(
    args: argparse.Namespace,
    camera: Any,
    sim_extrinsic: np.ndarray | None,
    second: OpenedCamera | None = None,
) -> Any:
    from strawpick.runtime.bundle import load_bundle, perception_loop
    from strawpick.runtime.calibration import load_extrinsic
    from strawpick.runtime.detector import OnnxDetector
    from strawpick.runtime.embedding import appearance_model
    from strawpick.runtime.perception import PerceptionConfig, PerceptionLoop
    from strawpick.runtime.zoo import DETECTOR, EMBEDDING_HEAD, shipped

    if args.bundle is not None:
        bundle = load_bundle(args.bundle)
        if second is not None and not bundle.extra_cameras_to_arm:
            raise UsageError(
                f"--second-source: the bundle {args.bundle} calibrates one camera "
                "(strawpick export bundle --second-calibration)"
            )
        return perception_loop(bundle, camera, [second.camera] if second is not None else [])
    # no model given: the project's own shipped detector and its embedding head (models/zoo)
    model = args.model or shipped(DETECTOR)
    descriptor_path = args.descriptor or (None if args.model else shipped(EMBEDDING_HEAD))
    if args.calibration is not None:
        extrinsic = load_extrinsic(args.calibration)
    elif sim_extrinsic is not None:
        extrinsic = sim_extrinsic
    else:
        raise UsageError("--model needs --calibration C.yaml (camera -> arm)")
    config = load_yaml(PerceptionConfig, args.config) if args.config else PerceptionConfig()
    detector = OnnxDetector(model, config.detector)
    descriptor = (
        appearance_model(descriptor_path, detector, config.descriptor_threads)
        if descriptor_path and config.use_descriptor
        else None
    )
    views = []
    if second is not None:
        if args.second_calibration is not None:
            views.append((second.camera, load_extrinsic(args.second_calibration)))
        elif second.camera_to_arm is not None:
            views.append((second.camera, second.camera_to_arm))
        else:
            raise UsageError("--second-source needs --second-calibration C2.yaml (with --model)")
    return PerceptionLoop(
        camera,
        detector,
        extrinsic,
        config,
        descriptor,
        detector.class_names,
        extra_views=views,
    )


def _show(image: np.ndarray) -> bool:
    """Show a frame; False when the user pressed q or Esc."""
    try:
        cv2.imshow("strawpick perceive", image)
        return cv2.waitKey(1) & 0xFF not in (27, ord("q"))
    except cv2.error:
        raise UsageError(
            "--show: this OpenCV has no GUI support "
            "(opencv-python-headless); use --out DIR, or install opencv-python"
        ) from None


def run(args: argparse.Namespace) -> int:
    from strawpick.runtime.camera_recording import EndOfRecording, RecordingTap, SessionRecorder
    from strawpick.runtime.threads import set_runtime_threads
    from strawpick.runtime.watch import EmptyWatch

    set_runtime_threads(1)  # BLAS for the tracker's small matrices; ONNX Runtime has its own
    camera, sim_extrinsic = _camera(args.source)
    if args.record is not None:
        camera = RecordingTap(camera, SessionRecorder(args.record, camera.intrinsics))
    second = _camera(args.second_source) if args.second_source else None
    loop = _loop(args, camera, sim_extrinsic, second)
    loop.set_target(args.target)
    log = None
    if args.out is not None:
        (args.out / "frames").mkdir(parents=True, exist_ok=True)
        log = (args.out / "snapshots.jsonl").open("w")
    index, watch = 0, EmptyWatch()
    try:
        while not args.frames or index < args.frames:
            try:
                step = loop.step()
            except EndOfRecording:
                break
            warning = watch.update(len(step.snapshot.berries))
            if warning:
                print(f"warning: {warning}", file=sys.stderr)
            image = annotate(step.frame.color, step.snapshot)
            if log is not None:
                line = snapshot_line(index, step.snapshot)
                if line is None:
                    print(
                        f"strawpick perceive: frame {index}: timestamp {step.snapshot.timestamp!r}"
                        " is not finite; not written to snapshots.jsonl",
                        file=sys.stderr,
                    )
                else:
                    log.write(line + "\n")
                cv2.imwrite(str(args.out / "frames" / f"{index:06d}.jpg"), image)
            if args.show and not _show(image):
                break
            index += 1
    finally:
        if log is not None:
            log.close()
        camera.close()
        if second is not None:
            second.camera.close()
    target = "" if args.target is not None else "; no --target: no target followed"
    print(
        watch.summary() + target + (f"; wrote {args.out}/snapshots.jsonl" if args.out else ""),
        file=sys.stderr,
    )
    return 0


PERCEIVE = Command(configure, run)
