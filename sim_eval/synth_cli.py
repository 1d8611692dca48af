"""``strawpick data synth``: render a labelled synthetic dataset in the simulator."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from strawpick.cli import Command


def _configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="output folder (new or empty)")
    parser.add_argument("--images", type=int, default=100, help="detection images")
    parser.add_argument("--seed", type=int, default=0, help="same seed, same dataset")
    parser.add_argument("--sequences", type=int, default=2, help="MOT tracking sequences")
    parser.add_argument("--sequence-frames", type=int, default=45, help="frames per sequence")
    parser.add_argument("--frames-per-scene", type=int, default=4)
    parser.add_argument(
        "--visibility-threshold",
        type=float,
        default=0.3,
        help="boxes less visible than this are marked, not dropped",
    )
    parser.add_argument("--no-reid", action="store_true", help="skip the re-ID crops")
    parser.add_argument("--masks", action="store_true", help="also write instance masks")


def _run(args: argparse.Namespace) -> int:
    from strawpick.sim_eval.synth import SynthConfig, synthesise

    try:
        cfg = SynthConfig(
            images=args.images,
            seed=args.seed,
            sequences=args.sequences,
            sequence_frames=args.sequence_frames,
            frames_per_scene=args.frames_per_scene,
            visibility_threshold=args.visibility_threshold,
            reid=not args.no_reid,
            masks=args.masks,
        )
        summary = synthesise(cfg, args.out)
    except (ValueError, OSError) as exc:
        print(f"strawpick data synth: {exc}", file=sys.stderr)
        return 1
    print(f"{args.out}: " + ", ".join(f"{v} {k}" for k, v in summary.items()))
    return 0


SYNTH = Command(_configure, _run)
