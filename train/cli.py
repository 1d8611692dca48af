"""``strawpick train detector`` and ``strawpick eval detector``: thin wrappers over
:func:`strawpick.train.detector.trainer.train_detector` and
:func:`strawpick.train.detector.evaluate.eval_detector`.

Training under ``torchrun`` (several processes, DDP) is the same command:
``torchrun --nproc_per_node=4 -m strawpick.cli train detector --cfg ... --data ...``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from strawpick.cli import Command
from strawpick.options import add_options, values_of
from strawpick.train.detector.config import EvalConfig, TrainConfig

#: the TrainConfig fields ``train detector`` exposes; not given, the --config YAML's value holds
TRAIN_FLAGS = (
    "mix_data",
    "mix_images",
    "weights",
    "cutoff",
    "freeze",
    "max_batches",
    "epochs",
    "resume",
    "workers",
    "eval_every",
    "seed",
)
#: the TrainConfig fields whose flag always counts (its default over the YAML's value)
TRAIN_GIVEN = ("device", "out")
#: the EvalConfig fields ``eval detector`` exposes
EVAL_OPTIONS = (
    "split",
    "out",
    "device",
    "conf_thresh",
    "confusion_conf",
    "obstacle_conf",
    "recall_target",
    "precision_floor",
    "width",
    "height",
)


def _train_configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cfg", required=True, help="darknet cfg: a file or a bundled name")
    p.add_argument(
        "--data", type=Path, required=True, help="dataset folder, obj.data or a data.yaml export"
    )
    p.add_argument(
        "--class-map",
        action="append",
        metavar="SRC=NAME[,...]",
        help="keep and rename the dataset's classes, e.g. 0=ripe (see strawpick data check)",
    )
    add_options(p, TrainConfig, TRAIN_FLAGS[:5], given_only=True)
    length = p.add_mutually_exclusive_group()
    add_options(length, TrainConfig, TRAIN_FLAGS[5:7], given_only=True)
    add_options(p, TrainConfig, TRAIN_GIVEN)  # always given: over the --config YAML's
    add_options(p, TrainConfig, TRAIN_FLAGS[7:], given_only=True)
    p.add_argument("--config", type=Path, help="YAML with more TrainConfig fields")


def _train_run(args: argparse.Namespace) -> int:
    from strawpick.config import from_mapping, load_mapping
    from strawpick.models.zoo import resolve_cfg
    from strawpick.train.detector.trainer import train_detector

    base = load_mapping(args.config) if args.config else {}
    cli = {
        "cfg": str(resolve_cfg(args.cfg)),
        "data": args.data,
        "class_map": tuple(args.class_map) if args.class_map else None,
        **values_of(args, (*TRAIN_FLAGS, *TRAIN_GIVEN)),
    }
    values = {
        **base,
        **{k: str(v) if isinstance(v, Path) else v for k, v in cli.items() if v is not None},
    }
    result = train_detector(from_mapping(TrainConfig, values, str(args.config or "command line")))
    if os.environ.get("RANK", "0") == "0":  # under torchrun only the main process reports
        metrics = ", ".join(f"{k} {v:.4f}" for k, v in result.metrics.items())
        print(f"trained {result.steps} steps into {result.out}: {metrics}")
    return 0


def _eval_configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cfg", required=True, help="darknet cfg: a file or a bundled name")
    p.add_argument("--weights", type=Path, required=True, help=".pt checkpoint or .weights")
    p.add_argument("--data", type=Path, required=True)
    add_options(p, EvalConfig, EVAL_OPTIONS)


def _eval_run(args: argparse.Namespace) -> int:
    from strawpick.models.zoo import resolve_cfg
    from strawpick.train.detector.evaluate import (
        eval_detector,
        operating_point_lines,
        usefulness_warnings,
    )

    config = EvalConfig(
        cfg=resolve_cfg(args.cfg),
        weights=args.weights,
        data=args.data,
        **values_of(args, EVAL_OPTIONS),
    )
    result, paths = eval_detector(config)
    for name, ap in zip(result.class_names, result.ap50, strict=True):
        print(f"AP@0.5 {name:<12} {100 * ap:6.2f} %")
    print(f"mAP@0.5      {100 * result.map50:6.2f} %   mAP@0.5:0.95 {100 * result.map50_95:6.2f} %")
    print(f"confusion at confidence {args.confusion_conf:g} (rows true, columns predicted):")
    labels = [*result.class_names, "none"]
    width = max(6, *(len(n) + 1 for n in labels))
    print(" " * (width + 7) + "".join(f"{n:>{width}}" for n in labels))
    for name, row in zip(labels, result.confusion.tolist(), strict=True):
        print(f"  true {name:<{width}}" + "".join(f"{v:>{width}d}" for v in row))
    print("operating points on the PR curves (detections scoring over the threshold):")
    for line in operating_point_lines(result):
        print(f"  {line}")
    for line in usefulness_warnings(result, args.confusion_conf):
        print(f"warning: {line}", file=sys.stderr)
    print(f"wrote into {args.out}/ (--out): {', '.join(p.name for p in paths.values())}")
    return 0


TRAIN_DETECTOR = Command(_train_configure, _train_run)
EVAL_DETECTOR = Command(_eval_configure, _eval_run)
