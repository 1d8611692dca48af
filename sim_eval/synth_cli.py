"""``strawpick data synth``: render a labelled synthetic dataset in the simulator."""

from __future__ import annotations

import argparse
from pathlib import Path

from strawpick.cli import Command
from strawpick.options import add_options, values_of
from strawpick.sim_eval.synth import SynthConfig, synthesise

#: The SynthConfig fields the command exposes (``--images``, ..., ``--no-reid``, ``--masks``).
OPTIONS = (
    "images",
    "seed",
    "sequences",
    "sequence_frames",
    "frames_per_scene",
    "visibility_threshold",
    "reid",
    "masks",
    "domain",
    "domain_off",
)


def _configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, help="output folder (new or empty)")
    add_options(parser, SynthConfig, OPTIONS)


def _run(args: argparse.Namespace) -> int:
    cfg = SynthConfig(**values_of(args, OPTIONS))
    summary = synthesise(cfg, args.out)
    print(f"{args.out}: " + ", ".join(f"{v} {k}" for k, v in summary.items()))
    return 0


SYNTH = Command(_configure, _run)
