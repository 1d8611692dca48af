"""``strawpick eval tracker``: a thin wrapper over
:func:`strawpick.sim_eval.tracking_eval.evaluate_mot_sequences`."""

from __future__ import annotations

import argparse
from pathlib import Path

from strawpick.cli import Command
from strawpick.options import add_options, values_of

#: the TrackingEvalConfig fields the command exposes (a flag not given: the field's default)
OPTIONS = (
    "detections",
    "descriptor",
    "detector",
    "out",
    "classes",
    "min_visibility",
    "seed",
    "plots",
)


def _configure(p: argparse.ArgumentParser) -> None:
    from strawpick.sim_eval.tracking_eval import TrackingEvalConfig

    p.add_argument("--sequences", type=Path, required=True, help="MOTChallenge sequence(s)")
    add_options(p, TrackingEvalConfig, OPTIONS[:4], given_only=True)
    p.add_argument("--tracker", type=Path, help="YAML with TrackerConfig fields")
    p.add_argument(
        "--deep-sort-defaults",
        action="store_true",
        help="deep_sort's motion noise and output convention",
    )
    add_options(p, TrackingEvalConfig, OPTIONS[4:], given_only=True)


def _run(args: argparse.Namespace) -> int:
    import yaml

    from strawpick.config import from_mapping, load_yaml, overlay, to_mapping
    from strawpick.runtime.tracking.tracker import TrackerConfig
    from strawpick.sim_eval.tracking_eval import TrackingEvalConfig, evaluate_mot_sequences

    # deep_sort's motion model and output convention as the base, or the swing-robust
    # defaults; YAML on top
    base = TrackerConfig.deep_sort() if args.deep_sort_defaults else TrackerConfig()
    overrides = to_mapping(load_yaml(TrackerConfig, args.tracker)) if args.tracker else {}
    if args.tracker:
        explicit = yaml.safe_load(args.tracker.read_text()) or {}
        overrides = {k: v for k, v in overrides.items() if k in explicit}
    tracker = from_mapping(TrackerConfig, {**to_mapping(base), **overrides}, "tracker")
    values = {"sequences": args.sequences, **values_of(args, OPTIONS)}
    cfg = from_mapping(
        TrackingEvalConfig,
        overlay({}, values),
        "eval tracker",
    )
    cfg = type(cfg)(**{**cfg.__dict__, "tracker": tracker})
    result = evaluate_mot_sequences(cfg)
    print(f"{'sequence':<24} {'MOTA':>7} {'IDF1':>7} {'IDsw':>6} {'frag':>6}")
    for name, m in result["sequences"].items():
        print(
            f"{name:<24} {m['MOTA']:>7.3f} {m['IDF1']:>7.3f} "
            f"{int(m['ID_switches']):>6} {int(m['fragmentations']):>6}"
        )
    print(f"summary: {cfg.out / 'summary.json'}")
    return 0


EVAL_TRACKER = Command(_configure, _run)
