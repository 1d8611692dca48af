"""The episode runner on the MuJoCo world: records well formed, same task -> same record,
identical for one and two worker processes."""

import json

import pytest

pytest.importorskip("mujoco")

from strawpick.sim_eval.judge import REASONS, STEPS, Trace, judge  # noqa: E402
from strawpick.sim_eval.parallel import run_tasks  # noqa: E402
from strawpick.sim_eval.runner import run_episode  # noqa: E402
from strawpick.sim_eval.suites import episode_tasks, load_suite  # noqa: E402


def _strip(record):
    return {k: v for k, v in record.items() if k != "wall_s"}


@pytest.fixture(scope="module")
def tasks():
    return episode_tasks(load_suite("smoke"), ["direct", "hybrid"], "oracle", episodes=1)


@pytest.fixture(scope="module")
def records(tasks, tmp_path_factory):
    path = tmp_path_factory.mktemp("ep") / "episodes.jsonl"
    return run_tasks(run_episode, tasks, path, workers=1, progress=False)


def test_records_are_judged_from_ground_truth(records):
    for r in records:
        assert r["error"] is None, r.get("error")
        o = r["outcome"]
        assert set(o["steps"]) == set(STEPS)
        assert o["success"] == all(o["steps"].values())
        assert (o["reason"] is None) == o["success"]
        assert o["reason"] is None or o["reason"] in REASONS
        trace = Trace.from_json(r["trace"])
        assert judge(trace).to_json() == o  # the judgement replays from the stored trace
        assert len(r["trajectory"]) > 5 and r["p1_errors"]
        json.dumps(r)


def test_same_task_gives_the_same_record(tasks, records):
    again = run_episode(tasks[1])
    assert _strip(again) == _strip(records[1])


def test_two_workers_give_identical_records(tasks, records, tmp_path):
    two = run_tasks(run_episode, tasks, tmp_path / "w2.jsonl", workers=2, progress=False)
    assert [_strip(r) for r in two] == [_strip(r) for r in records]


def test_ray_backend_gives_identical_records(tasks, records, tmp_path):
    pytest.importorskip("ray")
    on_ray = run_tasks(
        run_episode, tasks, tmp_path / "ray.jsonl", workers=2, backend="ray", progress=False
    )
    assert [_strip(r) for r in on_ray] == [_strip(r) for r in records]
