"""``strawpick export onnx`` and ``strawpick export bundle``.

    strawpick export onnx detector --cfg yolov4-tiny-strawberry --weights W.weights|last.pt
        --out detector.onnx [--size 416x416] [--output raw|decoded] [--dynamic-batch]
        [--resize letterbox|resize] [--images DIR] [--precision fp16|int8 --calib-images DIR]
    strawpick export onnx descriptor [--weights reid.pt] --out descriptor.onnx
    strawpick export bundle --detector D.onnx [--descriptor R.onnx] --calibration C.yaml
        [--second-calibration C2.yaml] [--perception-config P.yaml]
        [--picking-config runtime.yaml] --out BUNDLE_DIR

Every ONNX export is verified against torch (max abs diff and boxes after NMS printed); a
disagreement fails the command and leaves no file behind. An existing ``--out`` is replaced only
with ``--overwrite``; the files appear only once the export is complete.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from strawpick import CLASS_NAMES
from strawpick.cli import Command
from strawpick.errors import refuse_existing
from strawpick.export.config import DescriptorExportConfig, DetectorExportConfig
from strawpick.models.descriptor_config import DescriptorConfig
from strawpick.options import add_options, values_of

#: the DetectorExportConfig fields ``export onnx`` exposes (opset and model version also serve
#: the descriptor's export)
EXPORT_OPTIONS = ("output", "dynamic_batch", "batch_size", "opset", "resize", "model_version")


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    return w, h


def configure_onnx(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("network", choices=("detector", "descriptor"))
    parser.add_argument("--out", type=Path, required=True, help="the .onnx file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--cfg", help="darknet cfg (path or bundled name) for .weights")
    parser.add_argument("--weights", help=".weights, a training checkpoint .pt, or none: random")
    parser.add_argument("--size", type=_size, help="network input WIDTHxHEIGHT (default: cfg)")
    add_options(parser, DetectorExportConfig, EXPORT_OPTIONS[:5], flags={"batch_size": "--batch"})
    parser.add_argument("--names", type=Path, help="class names file (default: ripe, unripe)")
    add_options(parser, DetectorExportConfig, EXPORT_OPTIONS[5:])
    parser.add_argument("--train-config", type=Path, help="training YAML whose hash is recorded")
    parser.add_argument("--images", type=Path, help="real images for the parity check")
    parser.add_argument(
        "--allow-empty",
        action="store_true",
        help="export a detector whose verification kept no box (else refused)",
    )
    parser.add_argument("--precision", choices=("fp32", "fp16", "int8"), default="fp32")
    parser.add_argument("--calib-images", type=Path, help="int8 calibration images")
    parser.add_argument("--labels", type=Path, help="YOLO dataset folder for AP@0.5 before/after")
    parser.add_argument("--seed", type=int, default=0, help="seed for random weights")


def _export_detector(args: argparse.Namespace) -> Path:
    from strawpick.export.onnx_export import config_hash
    from strawpick.export.pipeline import export_and_verify_detector
    from strawpick.export.sources import load_detector_source
    from strawpick.models.zoo import load_names

    source = load_detector_source(args.cfg, args.weights, args.seed)
    print(f"detector: {source.description}")
    names = load_names(args.names) if args.names else source.class_names or CLASS_NAMES
    width, height = args.size or (None, None)
    config = DetectorExportConfig(
        input_width=width,
        input_height=height,
        class_names=tuple(names),
        **values_of(args, EXPORT_OPTIONS),
        train_config_hash=config_hash(args.train_config) or source.train_config_hash,
    )
    fp32 = args.out if args.precision == "fp32" else args.out.with_suffix(".fp32.onnx")
    export_and_verify_detector(
        source.model, fp32, config, args.images, allow_empty=args.allow_empty
    )
    if args.precision != "fp32":
        from strawpick.export.quantise import quantise_detector

        quantise_detector(fp32, args.out, args.precision, args.calib_images, args.labels)
    return args.out


def _export_descriptor(args: argparse.Namespace) -> Path:
    from strawpick.export.onnx_export import config_hash
    from strawpick.export.pipeline import export_and_verify_descriptor
    from strawpick.export.sources import load_descriptor_source

    input_hw = (args.size[1], args.size[0]) if args.size else DescriptorConfig().input_hw
    model, train_hash, description = load_descriptor_source(args.weights, input_hw, args.seed)
    print(f"descriptor: {description}")
    height, width = model.config.input_hw
    config = DescriptorExportConfig(
        dynamic_batch=True,
        opset=args.opset,
        model_version=args.model_version,
        train_config_hash=config_hash(args.train_config) or train_hash,
    )
    fp32 = args.out if args.precision == "fp32" else args.out.with_suffix(".fp32.onnx")
    export_and_verify_descriptor(
        model,
        fp32,
        config,
        input_width=width,
        input_height=height,
        feature_dim=model.config.feature_dim,
        images=args.images,
    )
    if args.precision != "fp32":
        from strawpick.export.quantise import quantise_descriptor

        quantise_descriptor(fp32, args.out, args.precision, args.calib_images)
    return args.out


def _outputs(args: argparse.Namespace) -> list[Path]:
    """The files an export writes: --out, and its .fp32.onnx beside it when quantised."""
    out = Path(args.out)
    return [out] if args.precision == "fp32" else [out, out.with_suffix(".fp32.onnx")]


def run_onnx(args: argparse.Namespace) -> int:
    outputs = _outputs(args)
    for out in outputs:
        refuse_existing(out, args.overwrite)
    # exported, verified and quantised in a temporary folder beside --out; the files are
    # renamed into place only when all of them are complete (a failure or Ctrl-C leaves none)
    folder = outputs[0].parent
    with tempfile.TemporaryDirectory(prefix=f".{outputs[0].name}.", dir=folder) as work:
        staged = argparse.Namespace(**{**vars(args), "out": Path(work) / outputs[0].name})
        if args.network == "detector":
            _export_detector(staged)
        else:
            _export_descriptor(staged)
        for out in reversed(outputs):  # --out last
            os.replace(Path(work) / out.name, out)
    print(f"wrote {outputs[0]}")
    return 0


def configure_bundle(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--detector", type=Path, required=True)
    parser.add_argument("--descriptor", type=Path)
    parser.add_argument("--calibration", type=Path, required=True, help="camera -> arm YAML")
    parser.add_argument(
        "--second-calibration",
        type=Path,
        help="a second camera's camera -> arm YAML (its views are fused with the first's)",
    )
    parser.add_argument("--perception-config", type=Path, help="PerceptionConfig YAML")
    parser.add_argument("--picking-config", type=Path, help="PickingConfig YAML (runtime.yaml)")
    parser.add_argument("--out", type=Path, required=True, help="the bundle folder")
    parser.add_argument("--overwrite", action="store_true")
    parser.add_argument(
        "--images", type=Path, help="images to run the bundle's detector on (the team's own)"
    )


def run_bundle(args: argparse.Namespace) -> int:
    from strawpick.export.bundle import check_detector, make_bundle
    from strawpick.runtime.detector import class_thresholds, describe_thresholds

    bundle = make_bundle(
        args.out,
        args.detector,
        args.calibration,
        args.descriptor,
        args.perception_config,
        args.picking_config,
        args.overwrite,
        args.second_calibration,
    )
    for name, entry in sorted(bundle.manifest["files"].items()):
        print(f"  {name:<18} {entry['bytes']:>10} bytes  sha256 {entry['sha256'][:16]}")
    print(f"bundle {bundle.folder}: verified (strawpick {bundle.manifest['strawpick_version']})")
    print(f"  classes: {bundle.roles.describe()}")
    print(f"  cameras: {1 + len(bundle.extra_cameras_to_arm)}")
    names = bundle.roles.names
    thresholds = class_thresholds(bundle.perception.detector, names, bundle.roles)
    print(f"  {describe_thresholds(names, thresholds)}")
    if args.images is None:
        print("no --images: the detector was not run on any image")
        return 0
    check = check_detector(bundle, args.images)
    print(check.line())
    if not check.berries:
        print(
            f"warning: the bundle's detector sees no berry in {check.n_images} images at its "
            f"{describe_thresholds(names, thresholds)}: on the robot it will "
            "report none (check `strawpick eval detector` and the images)",
            file=sys.stderr,
        )
    return 0


ONNX = Command(configure_onnx, run_onnx)
BUNDLE = Command(configure_bundle, run_bundle)
