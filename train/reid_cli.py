"""``strawpick train reid``: a thin wrapper over :func:`strawpick.train.reid.train_reid`."""

from __future__ import annotations

import argparse
from pathlib import Path

from strawpick.cli import Command
from strawpick.models.descriptor_config import DescriptorConfig
from strawpick.options import add_options, values_of
from strawpick.train.reid.config import ReidTrainConfig

#: the ReidTrainConfig fields the command exposes; a flag not given keeps the YAML's value
OPTIONS = (
    "out",
    "epochs",
    "identities_per_batch",
    "crops_per_identity",
    "lr",
    "device",
    "workers",
    "seed",
    "resume",
    "progress",
)
RENAMED = {"identities_per_batch": "--p", "crops_per_identity": "--k", "progress": "--no-progress"}


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", type=Path, required=True, help="identity folders (flat or split)")
    add_options(p, ReidTrainConfig, OPTIONS[:5], flags=RENAMED, given_only=True)
    h, w = DescriptorConfig().input_hw
    p.add_argument(
        "--input-size",
        type=int,
        nargs=2,
        metavar=("H", "W"),
        help=f"crop size, descriptor.input_hw [px] (default: {h} {w})",
    )
    add_options(p, ReidTrainConfig, OPTIONS[5:], flags=RENAMED, given_only=True)
    p.add_argument("--config", type=Path, help="YAML with more ReidTrainConfig fields")


def _run(args: argparse.Namespace) -> int:
    from strawpick.config import from_mapping, load_mapping, overlay
    from strawpick.train.reid.trainer import train_reid

    # the file's own keys only, so that flags and the file combine (--data with a file
    # that has no data key); the merged mapping is validated as a whole below
    base = load_mapping(args.config) if args.config else {}
    cli = {"data": args.data, **values_of(args, OPTIONS)}
    values = overlay(base, cli)
    if args.input_size:
        values["descriptor"] = {**values.get("descriptor", {}), "input_hw": args.input_size}
    cfg = from_mapping(ReidTrainConfig, values, "train reid")
    result = train_reid(cfg)
    last = result.history[-1]
    from strawpick.train.reid.trainer import MIN_VALIDATION_IDENTITIES

    n_valid = result.n_valid_identities
    caveat = (
        f" (on {n_valid} validation identities: not a meaningful figure)"
        if n_valid < MIN_VALIDATION_IDENTITIES
        else ""
    )
    print(
        f"epoch {int(last['epoch'])}: rank-1 {last['rank1']:.3f} rank-5 {last['rank5']:.3f} "
        f"mAP {last['mAP']:.3f}{caveat}; best {result.best}"
    )
    if result.test_metrics:
        t = result.test_metrics
        print(f"test: rank-1 {t['rank1']:.3f} rank-5 {t['rank5']:.3f} mAP {t['mAP']:.3f}")
    return 0


TRAIN_REID = Command(_configure, _run)
