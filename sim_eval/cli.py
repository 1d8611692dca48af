"""``strawpick sim eval``: the simulated picking evaluation, Table 1 and Table 2 per method.

    strawpick sim eval --suite cluster --methods direct,look_once,hybrid,hybrid_plus \\
        --perception oracle --workers 2 --out runs/cluster

Writes into ``--out``: ``episodes.jsonl`` (one line per finished episode; rerunning the same
command resumes), ``report.json`` and ``report.md`` (the tables), ``config.yaml`` (the suite and
the arguments), and PNG figures. The exit status is 1 when an episode crashed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from strawpick.cli import Command
from strawpick.config import ConfigError
from strawpick.errors import UsageError
from strawpick.runtime.picking_config import METHODS, parse_method_label
from strawpick.sim_eval.parallel import BACKENDS
from strawpick.sim_eval.suites import PERCEPTIONS, available_suites


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--suite",
        required=True,
        help=f"a suite name ({', '.join(available_suites())}), a YAML file, or 'all' (every "
        "bundled suite but smoke, each into OUT/<suite>)",
    )
    p.add_argument(
        "--methods",
        default=",".join(METHODS),
        help=f"comma-separated, among {', '.join(METHODS)} (default: all); hybrid_plus takes "
        "ablation suffixes: hybrid_plus-no_pushed_up, -no_captured, -no_recovery, -no_loop",
    )
    p.add_argument("--perception", choices=PERCEPTIONS, default="oracle")
    p.add_argument("--model", default=None, help="ONNX bundle for --perception model")
    p.add_argument("--episodes", type=int, default=None, help="override the suite's count")
    p.add_argument(
        "--cameras",
        type=int,
        choices=(1, 2),
        default=None,
        help="the robot's cameras (default: the suite's, 1); 2 adds the side camera "
        "(sim_eval.rig.second_camera), its views fused with the first's",
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--out", required=True, help="output folder (resumed when it exists)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--video", type=int, default=0, help="GIFs of the first N episodes")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no tables printed")


def _run(args: argparse.Namespace) -> int:
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not methods:
        raise UsageError(f"--methods: none given; choose among {', '.join(METHODS)}")
    for m in methods:
        try:
            parse_method_label(m)
        except ConfigError as exc:
            raise UsageError(f"--methods: {exc}") from None
    if args.perception == "model" and not args.model:
        raise UsageError("--perception model needs --model (an exported ONNX bundle)")
    if args.episodes is not None and args.episodes < 1:
        raise UsageError(f"--episodes: expected at least 1, got {args.episodes}")
    suites = [args.suite]
    if args.suite == "all":
        suites = [name for name in available_suites() if name != "smoke"]
    crashed = 0
    for suite in suites:
        out = str(Path(args.out) / suite) if args.suite == "all" else args.out
        status = _run_suite(args, suite, methods, out)
        if status == 130:
            return status
        crashed += status
    return 1 if crashed else 0


def _run_suite(args: argparse.Namespace, suite: str, methods: tuple[str, ...], out: str) -> int:
    """One suite into ``out``; 1 when an episode crashed, 130 when interrupted, else 0."""
    from strawpick.sim_eval.runner import evaluate

    try:
        result = evaluate(
            suite,
            methods,
            args.perception,
            out,
            episodes=args.episodes,
            workers=args.workers,
            backend=args.backend,
            model=args.model,
            figures=not args.no_figures,
            video=args.video,
            progress=not args.quiet,
            cameras=args.cameras,
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: the finished episodes are in {out}/episodes.jsonl; "
            "rerun the same command to resume",
            file=sys.stderr,
        )
        return 130
    if not args.quiet:
        print(result.markdown)
        print(f"wrote {result.out_dir}/report.md, report.json, episodes.jsonl")
    if result.crashed:
        print(
            f"{result.crashed} episode(s) crashed; see 'error' in episodes.jsonl", file=sys.stderr
        )
        return 1
    return 0


EVAL = Command(_configure, _run)
