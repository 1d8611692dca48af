"""Reports from episode records: the paper's Table 1 and Table 2, method beside method.

An episode record is the JSON line the runner writes per episode (see
:func:`strawpick.sim_eval.runner.run_episode`): ``id``, ``suite``, ``method``, ``perception``,
``scenario``, ``outcome`` (a judged :class:`~strawpick.sim_eval.judge.Outcome`, or None when the
episode crashed, with ``error`` holding the traceback), ``p1_errors`` (the positional accuracy
experiment) and ``trajectory``.

Only attempts count: an episode whose target perception never detected is reported per method
as ``not_attempted`` and left out of both tables, as the paper's 109 attempts were all on
detected targets. Every rate carries its 95% Wilson score interval and the number of episodes
behind it. Table 1's stage rows count only episodes that reached the stage with at least one
obstacle in its layer; before separation, detachment and the whole process count every episode
that reached them.
Cycle times are means over successes and over failures (simulation seconds).
The recoveries (hybrid_plus's, :mod:`strawpick.runtime.control.recovery`) count, per method and
kind, the attempts in which the robot ran one, its tries, and how many of those attempts the
judge then counted a success, with the failure reasons of the rest.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from strawpick.runtime.picking_config import RECOVERIES
from strawpick.sim_eval.judge import LAYERS, REASONS, STAGE_LAYER, STEPS
from strawpick.sim_eval.stats import paired_cell, wilson_interval

ROWS: tuple[str, ...] = (*STEPS, "whole_process")
ROW_LABELS: Mapping[str, str] = {
    "before_separation": "Before separation",
    "stage1": "Stage 1 (bottom)",
    "stage2": "Stage 2 (central)",
    "stage3": "Stage 3 (top)",
    "detachment": "Detachment",
    "whole_process": "Whole process",
}
REPORT_VERSION = 2
#: Episodes whose target was never detected are not attempts (the paper counted detected
#: targets only): outside Table 1 and Table 2, counted per method as ``not_attempted``.
NOT_ATTEMPTED = "target_undetected"


def rate_cell(k: int, n: int) -> dict[str, Any]:
    lo, hi = wilson_interval(k, n)
    return {"k": k, "n": n, "rate": (k / n) if n else None, "ci95": [lo, hi]}


def _attempted(record: Mapping[str, Any]) -> bool:
    """A judged episode whose target perception detected (the paper's attempts)."""
    o = record.get("outcome")
    return o is not None and o.get("reason") != NOT_ATTEMPTED


def _judged(records: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in records if _attempted(r)]


def table1(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Table 1 for one method's records: a rate cell per row plus the cycle times."""
    judged = _judged(records)
    out: dict[str, Any] = {}
    for row in ROWS:
        k = n = 0
        for r in judged:
            o = r["outcome"]
            if row == "whole_process":
                ok: bool | None = bool(o["success"])
            else:
                ok = o["steps"][row]
                if row in STAGE_LAYER and o["obstacles"][STAGE_LAYER[row]] == 0:
                    ok = None
            if ok is None:
                continue
            n += 1
            k += int(ok)
        out[row] = rate_cell(k, n)
    for name, success in (("cycle_success", True), ("cycle_failure", False)):
        times = [r["outcome"]["cycle_time"] for r in judged if r["outcome"]["success"] is success]
        out[name] = {"mean_s": (sum(times) / len(times)) if times else None, "n": len(times)}
    return out


def table2(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Table 2 for one method's records: per failed step, each reason's share of its failures."""
    out: dict[str, Any] = {}
    failures = [r["outcome"] for r in _judged(records) if not r["outcome"]["success"]]
    for step in STEPS:
        at = [o for o in failures if o["failed_step"] == step]
        reasons: dict[str, Any] = {}
        for key in REASONS:
            k = sum(1 for o in at if o["reason"] == key)
            if k:
                reasons[key] = {"k": k, "share": k / len(at)}
        out[step] = {"n": len(at), "reasons": reasons}
    return out


def recoveries(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per recovery kind: ``fired`` (attempts in which the robot ran it at least once),
    ``tries`` (all its runs), ``then_succeeded`` (a rate cell over the attempts it fired in:
    the pick was then judged a success) and ``failed`` (reason -> count for the others)."""
    out: dict[str, Any] = {}
    judged = _judged(records)
    for kind in RECOVERIES:
        fired: list[Mapping[str, Any]] = []
        tries = 0
        for r in judged:
            n = sum(1 for x in (r.get("pick") or {}).get("recoveries") or [] if x["kind"] == kind)
            if n:
                fired.append(r)
                tries += n
        ok = sum(1 for r in fired if r["outcome"]["success"])
        failed: dict[str, int] = {}
        for r in fired:
            if not r["outcome"]["success"]:
                key = str(r["outcome"]["reason"])
                failed[key] = failed.get(key, 0) + 1
        out[kind] = {
            "fired": len(fired),
            "tries": tries,
            "then_succeeded": rate_cell(ok, len(fired)),
            "failed": failed,
        }
    return out


def by_obstacles(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Whole-process success against the number of obstacles in each layer: layer -> count ->
    rate cell."""
    out: dict[str, dict[str, Any]] = {}
    judged = _judged(records)
    for layer in LAYERS:
        counts = sorted({int(r["outcome"]["obstacles"][layer]) for r in judged})
        out[layer] = {}
        for c in counts:
            sel = [r for r in judged if r["outcome"]["obstacles"][layer] == c]
            out[layer][str(c)] = rate_cell(sum(r["outcome"]["success"] for r in sel), len(sel))
    return out


def accuracy(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The positional accuracy experiment (Fig. 12): planned P1 vs the true tip, per class."""
    out: dict[str, Any] = {}
    for cls in ("ripe", "unripe"):
        errs = sorted(
            float(e["error"]) for r in records for e in r.get("p1_errors") or [] if e["cls"] == cls
        )
        if errs:
            mid = len(errs) // 2
            median = errs[mid] if len(errs) % 2 else (errs[mid - 1] + errs[mid]) / 2
            out[cls] = {"n": len(errs), "mean_m": sum(errs) / len(errs), "median_m": median}
        else:
            out[cls] = {"n": 0, "mean_m": None, "median_m": None}
    return out


def _method(record: Mapping[str, Any]) -> str:
    """The method of a record; a crashed episode's record holds it in its task."""
    return str(record.get("method") or record.get("task", {}).get("method"))


def flatten_picks(records: Iterable[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Records as the tables count them: a sequential episode's record (with ``picks``) becomes
    one record per pick; other records (single picks, crashes) stay as they are."""
    out: list[Mapping[str, Any]] = []
    for r in records:
        if r.get("error") is None and isinstance(r.get("picks"), list):
            out.extend(r["picks"])
        else:
            out.append(r)
    return out


def build_report(records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Any]:
    """The whole report as JSON-ready data, methods in the order of ``meta['methods']``; a
    sequential suite's picks count one by one (:func:`flatten_picks`)."""
    records = flatten_picks(records)
    methods = list(meta.get("methods") or sorted({_method(r) for r in records}))
    per: dict[str, Any] = {}
    for m in methods:
        rec = sorted((r for r in records if _method(r) == m), key=lambda r: r["id"])
        per[m] = {
            "episodes": len(rec),
            "crashed": sum(1 for r in rec if r.get("outcome") is None),
            "not_attempted": sum(
                1 for r in rec if (r.get("outcome") or {}).get("reason") == NOT_ATTEMPTED
            ),
            "table1": table1(rec),
            "table2": table2(rec),
            "by_obstacles": by_obstacles(rec),
            "accuracy": accuracy(rec),
            "recoveries": recoveries(rec),
        }
    return {
        "version": REPORT_VERSION,
        "meta": dict(meta),
        "methods": per,
        "paired": paired(records, methods),
    }


def _pair_key(record: Mapping[str, Any]) -> tuple[int, int]:
    """What makes two methods' records a pair: the episode (scene) index and, in a sequential
    suite, the pick's place in the plant's order (``pick_index``)."""
    return int(record["index"]), int(record.get("pick_index", 0))


def paired(records: Sequence[Mapping[str, Any]], methods: Sequence[str]) -> list[dict[str, Any]]:
    """Every pair of methods (in ``methods`` order) compared on the attempts they share: the
    counts of the 2 x 2 table, the exact McNemar p and the paired difference (A - B) with
    Newcombe's 95% interval (see :mod:`strawpick.sim_eval.stats`)."""
    success: dict[str, dict[tuple[int, int], bool]] = {m: {} for m in methods}
    for r in _judged(records):
        m = _method(r)
        if m in success and "index" in r:
            success[m][_pair_key(r)] = bool(r["outcome"]["success"])
    out = []
    for i, a in enumerate(methods):
        for b in methods[i + 1 :]:
            out.append({"a": a, "b": b, **paired_cell(success[a], success[b])})
    return out


def validate_report(report: Mapping[str, Any]) -> None:
    """Raise ValueError naming the first malformed field of a report."""
    if report.get("version") != REPORT_VERSION:
        raise ValueError(f"report.version: expected {REPORT_VERSION}, got {report.get('version')}")
    methods = report.get("methods")
    if not isinstance(methods, Mapping) or not methods:
        raise ValueError("report.methods: expected a non-empty mapping")
    for m, body in methods.items():
        for row in ROWS:
            cell = body["table1"].get(row)
            if cell is None:
                raise ValueError(f"report.methods.{m}.table1.{row}: missing")
            if not 0 <= cell["k"] <= cell["n"] <= body["episodes"]:
                raise ValueError(f"report.methods.{m}.table1.{row}: bad counts {cell}")
            lo, hi = cell["ci95"]
            if not 0.0 <= lo <= hi <= 1.0:
                raise ValueError(f"report.methods.{m}.table1.{row}.ci95: bad interval {lo, hi}")
        for step in STEPS:
            t2 = body["table2"][step]
            total = sum(v["k"] for v in t2["reasons"].values())
            if total != t2["n"]:
                raise ValueError(f"report.methods.{m}.table2.{step}: {total} reasons != {t2['n']}")
        for kind, cell in (body.get("recoveries") or {}).items():
            k, n = cell["then_succeeded"]["k"], cell["fired"]
            if not 0 <= k <= n <= cell["tries"] or n > body["episodes"]:
                raise ValueError(f"report.methods.{m}.recoveries.{kind}: bad counts {cell}")
    for row in report.get("paired", []):
        counts = row["both"] + row["only_a"] + row["only_b"] + row["neither"]
        if counts != row["n"] or not 0.0 <= row["mcnemar_p"] <= 1.0:
            raise ValueError(f"report.paired.{row['a']}_vs_{row['b']}: bad counts or p {row}")


def format_rate_cell(cell: Mapping[str, Any]) -> str:
    """A Table 1 cell (rate, ci95, n) as "62.5% [31-86] (n=8)", or "n/a (n=0)"."""
    if not cell["n"]:
        return "n/a (n=0)"
    lo, hi = cell["ci95"]
    return f"{100 * cell['rate']:.1f}% [{100 * lo:.0f}-{100 * hi:.0f}] (n={cell['n']})"


def render_markdown(report: Mapping[str, Any]) -> str:
    """Table 1 and Table 2 as Markdown, one column per method."""
    meta = report["meta"]
    methods = list(report["methods"])
    per = report["methods"]
    head = "| | " + " | ".join(methods) + " |\n|---|" + "---|" * len(methods)
    lines = [
        f"# Simulated picking evaluation: suite `{meta.get('suite')}`, "
        f"perception `{meta.get('perception')}`",
        "",
        "Episodes per method: "
        + ", ".join(
            f"{m} {per[m]['episodes']} ({per[m]['crashed']} crashed, "
            f"{per[m].get('not_attempted', 0)} not attempted: target never detected)"
            for m in methods
        ),
        "",
        "## Table 1: success rate per step (95% Wilson CI, episodes counted)",
        "",
        head,
    ]
    for row in ROWS:
        cells = [format_rate_cell(per[m]["table1"][row]) for m in methods]
        lines.append(f"| {ROW_LABELS[row]} | " + " | ".join(cells) + " |")
    cycles = (("cycle_failure", "Cycle time, failures"), ("cycle_success", "Cycle time, successes"))
    for name, label in cycles:
        cells = []
        for m in methods:
            c = per[m]["table1"][name]
            mean = c["mean_s"]
            cells.append("n/a (n=0)" if mean is None else f"{mean:.1f} s (n={c['n']})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "## Table 2: failure reasons, share of the failures at each step", "", head]
    for step in STEPS:
        lines.append(
            f"| **{ROW_LABELS[step]}** | "
            + " | ".join(f"{per[m]['table2'][step]['n']} failures" for m in methods)
            + " |"
        )
        keys = [k for k in REASONS if any(k in per[m]["table2"][step]["reasons"] for m in methods)]
        for key in keys:
            cells = []
            for m in methods:
                v = per[m]["table2"][step]["reasons"].get(key)
                cells.append(f"{100 * v['share']:.1f}% ({v['k']})" if v else "")
            lines.append(f"| {REASONS[key]} | " + " | ".join(cells) + " |")
    lines += ["", *render_recoveries(per, methods, head)]
    lines += ["", *render_paired(report.get("paired") or [])]
    lines += ["", "## Positional accuracy (planned P1 vs true tip)", "", head]
    for cls in ("ripe", "unripe"):
        cells = []
        for m in methods:
            a = per[m]["accuracy"][cls]
            cells.append("n/a" if not a["n"] else f"mean {1000 * a['mean_m']:.1f} mm (n={a['n']})")
        lines.append(f"| {cls} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render_recoveries(per: Mapping[str, Any], methods: Sequence[str], head: str) -> list[str]:
    """The recoveries as Markdown lines: per kind, how often it fired and how often the pick
    then succeeded (the failure reasons of the rest)."""
    lines = [
        "## Recoveries: attempts they fired in (tries), then judged a success",
        "",
        head,
    ]
    for kind in RECOVERIES:
        cells = []
        for m in methods:
            c = (per[m].get("recoveries") or {}).get(kind)
            if not c or not c["fired"]:
                cells.append("0")
                continue
            ok = c["then_succeeded"]
            failed = ", ".join(f"{k} {v}" for k, v in sorted(c["failed"].items()))
            cells.append(
                f"{c['fired']} ({c['tries']} tries), {ok['k']} succeeded"
                + (f"; failed: {failed}" if failed else "")
            )
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    return lines


def render_paired(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The paired comparisons as Markdown lines (a heading, a note and one row per pair)."""
    lines = [
        "## Paired comparison on shared scenes (A vs B)",
        "",
        "Pairs: attempts of both methods on the same scene. Exact McNemar p (two-sided binomial "
        "on the discordant pairs); A - B: paired difference of success rates with Newcombe's "
        "95% hybrid score interval for paired proportions.",
        "",
        "| A vs B | pairs | both succeed | only A | only B | both fail | A - B [95% CI] "
        "| McNemar p |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if row["n"]:
            lo, hi = row["ci95"]
            diff = f"{100 * row['difference']:+.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"
        else:
            diff = "n/a"
        lines.append(
            f"| {row['a']} vs {row['b']} | {row['n']} | {row['both']} | {row['only_a']} "
            f"| {row['only_b']} | {row['neither']} | {diff} | {row['mcnemar_p']:.3g} |"
        )
    return lines


def write_report(
    records: Sequence[Mapping[str, Any]], meta: Mapping[str, Any], out_dir: str | Path
) -> dict[str, Any]:
    """Build, validate and write ``report.json`` and ``report.md`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = build_report(records, meta)
    validate_report(report)
    (out / "report.json").write_text(json.dumps(report, indent=1, sort_keys=False))
    (out / "report.md").write_text(render_markdown(report))
    return report
