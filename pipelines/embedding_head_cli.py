"""``strawpick train embedding-head``: a thin wrapper over
:func:`strawpick.pipelines.embedding_head.train_and_export_embedding_head`."""

from __future__ import annotations

import argparse
from pathlib import Path

from strawpick.cli import Command
from strawpick.models.embedding_head_config import EmbeddingHeadConfig
from strawpick.options import add_options, values_of
from strawpick.train.embedding.config import EmbeddingTrainConfig

#: the EmbeddingTrainConfig fields the command exposes; a flag not given keeps the YAML's value
OPTIONS = ("out", "epochs", "model_version", "seed", "progress")
#: the fields of its ``head`` (EmbeddingHeadConfig) the command exposes
HEAD_OPTIONS = ("layer", "pool", "sampling")


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--detector", type=Path, required=True, help="the detector's ONNX file")
    p.add_argument(
        "--weights",
        type=Path,
        required=True,
        help="darknet .weights (with --cfg) or training checkpoint the ONNX was exported from",
    )
    p.add_argument("--cfg", help="darknet cfg (path or bundled name) for .weights")
    p.add_argument("--sequences", type=Path, required=True, help="MOT training sequences")
    p.add_argument("--val-sequences", type=Path, required=True, help="MOT validation sequences")
    add_options(p, EmbeddingTrainConfig, ("out",), given_only=True)
    add_options(p, EmbeddingHeadConfig, HEAD_OPTIONS, given_only=True)
    add_options(p, EmbeddingTrainConfig, OPTIONS[1:], given_only=True)
    p.add_argument("--config", type=Path, help="YAML with more EmbeddingTrainConfig fields")


def _run(args: argparse.Namespace) -> int:
    from strawpick.config import from_mapping, load_mapping, overlay
    from strawpick.pipelines.embedding_head import train_and_export_embedding_head

    base = load_mapping(args.config) if args.config else {}
    cli = {
        "detector": args.detector,
        "weights": args.weights,
        "cfg": args.cfg,
        "sequences": args.sequences,
        "val_sequences": args.val_sequences,
        **values_of(args, OPTIONS),
    }
    values = overlay(base, cli)
    head = values_of(args, HEAD_OPTIONS)
    if any(v is not None for v in head.values()):
        values["head"] = overlay(values.get("head", {}), head)
    cfg = from_mapping(EmbeddingTrainConfig, values, "train embedding-head")
    result = train_and_export_embedding_head(cfg)
    best = result.best
    print(
        f"best epoch {int(best['epoch'])}: rank-1 {best['rank1']:.3f} mAP {best['mAP']:.3f}; "
        f"wrote {result.onnx}"
    )
    return 0


TRAIN_EMBEDDING_HEAD = Command(_configure, _run)
