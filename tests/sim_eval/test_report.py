"""Reports from episode records: counts, Wilson intervals, the paper's table shapes."""

import json

import pytest

from strawpick.sim_eval.judge import STEPS
from strawpick.sim_eval.report import (
    build_report,
    render_markdown,
    table1,
    validate_report,
    wilson_interval,
    write_report,
)


def _rec(i, method, failed=None, reason=None, obstacles=(1, 1, 0), t=7.0):
    steps = {}
    reached = True
    for s in STEPS:
        if not reached:
            steps[s] = None
        elif s == failed:
            steps[s] = False
            reached = False
        else:
            steps[s] = True
    return {
        "id": f"{method}/{i:03d}",
        "method": method,
        "index": i,
        "outcome": {
            "steps": steps,
            "obstacles": dict(zip(("bottom", "central", "top"), obstacles, strict=True)),
            "success": failed is None,
            "failed_step": failed,
            "reason": reason,
            "cycle_time": t,
        },
        "p1_errors": [{"cls": "ripe", "error": 0.007}, {"cls": "unripe", "error": 0.009}],
    }


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(68, 109)  # the paper's 62.4% of 109 attempts
    assert lo == pytest.approx(0.530, abs=1e-3) and hi == pytest.approx(0.709, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert wilson_interval(5, 5)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_stage_rows_count_only_episodes_with_an_obstacle_in_the_layer():
    recs = [
        _rec(0, "hybrid"),
        _rec(1, "hybrid", failed="stage1", reason="latency", obstacles=(0, 1, 0), t=9.0),
        _rec(2, "hybrid", failed="stage2", reason="inaccurate_drag"),
        _rec(3, "hybrid", failed="before_separation", reason="occlusion", t=1.0),
    ]
    t1 = table1(recs)
    assert (t1["before_separation"]["k"], t1["before_separation"]["n"]) == (3, 4)
    assert (t1["stage1"]["k"], t1["stage1"]["n"]) == (2, 2)  # episode 1 has no bottom obstacle
    assert (t1["stage2"]["k"], t1["stage2"]["n"]) == (1, 2)
    assert t1["stage3"]["n"] == 0 and t1["stage3"]["rate"] is None
    assert (t1["whole_process"]["k"], t1["whole_process"]["n"]) == (1, 4)
    assert t1["cycle_success"] == {"mean_s": 7.0, "n": 1}
    assert t1["cycle_failure"]["mean_s"] == pytest.approx((9 + 7 + 1) / 3)


def test_report_json_and_markdown(tmp_path):
    recs = [_rec(i, m) for m in ("look_once", "hybrid") for i in range(3)]
    recs.append(_rec(9, "hybrid", failed="detachment", reason="failed_cut"))
    recs.append({"id": "hybrid/crash", "method": "hybrid", "outcome": None, "error": "boom"})
    recs.append(_rec(8, "hybrid", failed="before_separation", reason="target_undetected"))
    meta = {"suite": "smoke", "perception": "oracle", "methods": ["look_once", "hybrid"]}
    rep = write_report(recs, meta, tmp_path)
    back = json.loads((tmp_path / "report.json").read_text())
    assert back == json.loads(json.dumps(rep))
    h = back["methods"]["hybrid"]
    assert h["episodes"] == 6 and h["crashed"] == 1 and h["not_attempted"] == 1
    assert h["table1"]["before_separation"]["n"] == 4  # the undetected target is no attempt
    assert h["table2"]["detachment"] == {"n": 1, "reasons": {"failed_cut": {"k": 1, "share": 1.0}}}
    assert h["accuracy"]["ripe"]["mean_m"] == pytest.approx(0.007)
    md = (tmp_path / "report.md").read_text()
    assert "| | look_once | hybrid |" in md
    assert "Whole process" in md and "d. failed cut" in md and "(n=4)" in md


def test_malformed_reports_are_refused():
    rep = build_report([_rec(0, "direct")], {"suite": "s", "methods": ["direct"]})
    validate_report(rep)
    rep["methods"]["direct"]["table1"]["stage2"]["k"] = 5
    with pytest.raises(ValueError, match="table1.stage2"):
        validate_report(rep)
    with pytest.raises(ValueError, match="version"):
        validate_report({"version": 0})
    assert "direct" in render_markdown(build_report([_rec(0, "direct")], {"suite": "s"}))


def test_recoveries_count_attempts_tries_and_the_picks_that_then_succeeded():
    from strawpick.sim_eval.report import recoveries

    def rec(success, reason, kinds):
        recs = [{"kind": k, "n": 1, "reason": "why", "t": 0.0} for k in kinds]
        return {"outcome": {"success": success, "reason": reason}, "pick": {"recoveries": recs}}

    records = [
        rec(True, None, ["captured"]),
        rec(False, "difficult", ["captured", "captured"]),
        rec(False, "undetected", ["captured", "pushed_up"]),
        rec(True, None, []),
        rec(False, "target_undetected", ["captured"]),  # not an attempt
        {"outcome": None, "error": "crash"},
    ]
    out = recoveries(records)
    cap, up = out["captured"], out["pushed_up"]
    assert (cap["fired"], cap["tries"], cap["then_succeeded"]["k"]) == (3, 4, 1)
    assert cap["then_succeeded"]["n"] == 3
    assert cap["failed"] == {"difficult": 1, "undetected": 1}
    assert (up["fired"], up["tries"], up["then_succeeded"]["k"], up["failed"]) == (
        1,
        1,
        0,
        {"undetected": 1},
    )
