"""The parallel runner: same records for any worker count and backend, resume after a stop."""

import json

import pytest

from strawpick.sim_eval.parallel import read_jsonl, run_tasks, seeded_draw


def _tasks(n: int) -> list[dict]:
    return [{"id": f"t{i:03d}", "seed": 1000 + i, "n": 4} for i in range(n)]


def test_records_identical_for_one_and_two_workers(tmp_path):
    one = run_tasks(seeded_draw, _tasks(6), tmp_path / "a.jsonl", workers=1, progress=False)
    two = run_tasks(seeded_draw, _tasks(6), tmp_path / "b.jsonl", workers=2, progress=False)
    assert one == two
    assert [r["id"] for r in one] == [t["id"] for t in _tasks(6)]
    assert sorted(read_jsonl(tmp_path / "b.jsonl"), key=lambda r: r["id"]) == one


def test_resume_skips_done_and_drops_a_torn_line(tmp_path):
    path = tmp_path / "ep.jsonl"
    first = run_tasks(seeded_draw, _tasks(3), path, progress=False)
    with path.open("a") as f:
        f.write('{"id": "t003", "draws": [0.1')  # a write cut short by a kill
    calls = []

    def counting(task):
        calls.append(task["id"])
        return seeded_draw(task)

    allr = run_tasks(counting, _tasks(5), path, progress=False)
    assert calls == ["t003", "t004"]
    assert allr[:3] == first
    lines = path.read_text().splitlines()
    assert len(lines) == 5 and all(json.loads(x)["id"] for x in lines)


def test_a_crashing_episode_is_recorded_and_rerun_on_resume(tmp_path):
    path = tmp_path / "ep.jsonl"
    tasks = _tasks(2)
    tasks[1] = {**tasks[1], "fail": True}
    recs = run_tasks(seeded_draw, tasks, path, progress=False)
    assert recs[0]["error"] is None
    assert "asked to fail" in recs[1]["error"]
    fixed = run_tasks(seeded_draw, _tasks(2), path, progress=False)
    assert fixed[1]["error"] is None


def test_bad_arguments_are_refused(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        run_tasks(seeded_draw, _tasks(1), tmp_path / "x.jsonl", backend="slurm")
    with pytest.raises(ValueError, match="unique"):
        run_tasks(seeded_draw, _tasks(1) * 2, tmp_path / "x.jsonl")


def test_ray_backend_matches_local(tmp_path):
    pytest.importorskip("ray")
    local = run_tasks(seeded_draw, _tasks(4), tmp_path / "l.jsonl", workers=1, progress=False)
    ray_ = run_tasks(
        seeded_draw, _tasks(4), tmp_path / "r.jsonl", workers=2, backend="ray", progress=False
    )
    assert ray_ == local
