"""Typed episode tasks: what a run's episodes are, checked at construction, picklable, and
turned into plain data for an error record."""

import json
import pickle
from dataclasses import replace

import pytest

from strawpick.config import ConfigError, from_mapping
from strawpick.sim_eval.parallel import run_tasks, safe_call, task_id
from strawpick.sim_eval.suites import SuiteConfig, episode_tasks, load_suite


def test_tasks_share_scenes_across_methods_and_carry_the_suite():
    suite = load_suite("smoke")
    tasks = episode_tasks(suite, ["look_once", "hybrid"], "oracle", episodes=3)
    assert [t.id for t in tasks[:2]] == [
        "smoke/oracle/look_once/00000",
        "smoke/oracle/hybrid/00000",
    ]
    a, b = tasks[0], tasks[1]
    assert (a.scene_seed, a.noise_seed, a.kind, a.index) == (b.scene_seed, b.noise_seed, b.kind, 0)
    assert a.suite is suite and a.model is None
    assert len({t.scene_seed for t in tasks}) == 3
    assert pickle.loads(pickle.dumps(a)) == a  # travels to spawned workers and Ray
    data = a.to_json()
    json.dumps(data)
    assert from_mapping(SuiteConfig, data["suite"]) == suite
    assert task_id(a) == a.id and task_id({"id": "x"}) == "x"


def test_a_bad_task_is_refused_naming_the_field():
    (t,) = episode_tasks(load_suite("smoke"), ["hybrid"], "oracle", episodes=1)
    with pytest.raises(ConfigError, match="method 'hybird'"):
        replace(t, method="hybird")
    with pytest.raises(ConfigError, match="needs a model bundle"):
        replace(t, perception="model")
    assert replace(t, perception="model", model="m.onnx").model == "m.onnx"


def _fails(task):
    raise RuntimeError(f"no world for {task.id}")


def test_a_crashed_typed_task_keeps_its_plain_data(tmp_path):
    (t,) = episode_tasks(load_suite("smoke"), ["direct"], "oracle", episodes=1)
    record = safe_call(_fails, t)
    assert record["id"] == t.id and "no world for" in record["error"]
    assert record["task"]["scene_seed"] == t.scene_seed and record["task"]["method"] == "direct"
    (again,) = run_tasks(_fails, [t], tmp_path / "e.jsonl", progress=False)
    assert again["error"] and again["task"] == t.to_json()


def test_ablation_labels_are_methods_of_a_run_and_bad_ones_are_refused(tmp_path, capsys):
    from strawpick.cli import main

    suite = load_suite("smoke")
    tasks = episode_tasks(suite, ["hybrid_plus", "hybrid_plus-no_captured"], "oracle", episodes=1)
    assert [t.method for t in tasks] == ["hybrid_plus", "hybrid_plus-no_captured"]
    with pytest.raises(ConfigError, match="unknown recovery 'wind'"):
        replace(tasks[0], method="hybrid_plus-no_wind")
    with pytest.raises(ConfigError, match="SuiteConfig.methods: method 'hybrid-no_captured'"):
        SuiteConfig(methods=("hybrid-no_captured",))
    argv = ["sim", "eval", "--suite", "smoke", "--methods", "hybrid_plus-no_wind"]
    assert main([*argv, "--out", str(tmp_path / "run")]) == 2
    assert "unknown recovery 'wind'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
