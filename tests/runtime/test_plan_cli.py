import json

import pytest

from strawpick.cli import main


def scene(tmp_path, **extra):
    data = {
        "target": {"center_m": [0.30, 0.05, 0.20], "size_m": [0.03, 0.03, 0.04]},
        "obstacles": [
            {"center_m": [0.285, 0.05, 0.16], "size_m": [0.025, 0.025, 0.025], "cls": "unripe"},
            {"center_m": [0.28, 0.055, 0.1975], "size_m": [0.025, 0.025, 0.025], "cls": "ripe"},
        ],
        **extra,
    }
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(data))
    return path


def test_plan_prints_the_issue_shape(tmp_path, capsys):
    assert main(["plan", str(scene(tmp_path))]) == 0
    out = json.loads(capsys.readouterr().out)
    s1 = out["stage1"]
    assert s1["mode"] == "push"
    assert s1["P0"] == pytest.approx([0.335, 0.05, 0.179])
    assert s1["P1"] == pytest.approx([0.30, 0.05, 0.179])
    assert s1["push"] == pytest.approx([-0.035, 0.0])
    (rnd,) = out["stage2"]
    assert rnd["group"] == [1]
    assert set(rnd) >= {"group", "A", "B", "C", "D", "drag"}
    assert rnd["A"] == pytest.approx([0.30, 0.05, 0.185])
    assert out["stage3"] == []


def test_plan_methods_and_gripper_override(tmp_path, capsys):
    path = scene(tmp_path, gripper={"r_gri": 0.02})
    assert main(["plan", str(path), "--method", "direct"]) == 0
    direct = json.loads(capsys.readouterr().out)
    expected = {"mode": "direct", "P0": None, "P1": [0.3, 0.05, 0.149], "push": None}
    assert direct["stage1"] == expected
    assert direct["stage2"] == [] and direct["stage3"] == []
    assert main(["plan", str(path), "--method", "look_once"]) == 0
    once = json.loads(capsys.readouterr().out)
    assert once["stage1"]["push"] == pytest.approx([-0.04, 0.0])  # r_bot = 2 x 0.02
    assert once["look_once"]["approach"][-1] == pytest.approx([0.30, 0.05, 0.179])


def test_plan_errors_name_the_field(tmp_path, capsys):
    bad = scene(tmp_path, gripper={"r_gri": 17.5})
    assert main(["plan", str(bad)]) == 2
    assert "r_gri = 17.5 is outside" in capsys.readouterr().err
    (tmp_path / "b.json").write_text('{"target": {"center_m": [0, 0], "size_m": [1, 1, 1]}}')
    assert main(["plan", str(tmp_path / "b.json")]) == 2
    assert "target: Box3D.center: expected shape (3,)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"gripper": {"r_gri": float("nan")}},
            "gripper: GripperConfig.r_gri = nan is not a finite",
        ),
        ({"gripper": {"r_gri": float("inf")}}, "GripperConfig.r_gri = inf is not a finite"),
        (
            {"target": {"center_m": [5.8, 0.0, 0.2], "size_m": [0.03, 0.03, 0.04]}},
            "target out of the arm's reach (P1,l): point [5.8, 0.0, 0.149] is unreachable: "
            "horizontal reach 5.8000 m",
        ),
        (
            {"target": {"center_m": [1e300, 0.05, 0.2], "size_m": [0.03, 0.03, 0.04]}},
            "target: center_m [1e+300, 0.05, 0.2] is beyond 100 m of the arm",
        ),
        (
            {"obstacles": [{"center_m": [0.3, -1e300, 0.2], "size_m": [0.03, 0.03, 0.04]}]},
            "obstacles[0]: center_m [0.3, -1e+300, 0.2] is beyond 100 m",
        ),
        (
            {"obstacles": [{"center_m": [0.3, 0.0, 0.2], "size_m": [0.03, 1e300, 0.04]}]},
            "obstacles[0]: size_m [0.03, 1e+300, 0.04] is over 1 m",
        ),
        (
            {"target": {"center_m": [0.3, float("nan"), 0.2], "size_m": [0.03, 0.03, 0.04]}},
            "target: Box3D.center",
        ),
    ],
)
def test_bad_scene_values_are_refused_with_the_field(tmp_path, capsys, change, message):
    path = scene(tmp_path, **change)
    assert main(["plan", str(path)]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and str(path) in captured.err
    assert captured.out == ""


def test_reach_is_the_configured_arm(tmp_path, capsys):
    far = scene(tmp_path, target={"center_m": [0.9, 0.0, 0.2], "size_m": [0.03, 0.03, 0.04]})
    assert main(["plan", str(far)]) == 2  # the default arm reaches 0.45 m
    assert "out of the arm's reach" in capsys.readouterr().err
    cfg = tmp_path / "runtime.yaml"
    cfg.write_text("scara:\n  l1: 0.6\n  l2: 0.5\n")
    assert main(["plan", str(far), "--config", str(cfg)]) == 0
    assert json.loads(capsys.readouterr().out)["stage1"]["P1"][0] == pytest.approx(0.9)


def _old_keys(box: dict) -> dict:
    return {{"center_m": "center", "size_m": "size"}.get(k, k): v for k, v in box.items()}


def test_a_scene_with_the_earlier_keys_is_read_with_one_warning(tmp_path, capsys, caplog):
    new = json.loads(scene(tmp_path).read_text())
    assert main(["plan", str(scene(tmp_path))]) == 0
    want = json.loads(capsys.readouterr().out)
    assert not [r for r in caplog.records if "deprecated" in r.getMessage()]
    old = {
        "target": _old_keys(new["target"]),
        "obstacles": [_old_keys(o) for o in new["obstacles"]],
    }
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    assert main(["plan", str(path)]) == 0
    assert json.loads(capsys.readouterr().out) == want
    (warning,) = [r for r in caplog.records if "deprecated" in r.getMessage()]
    assert "'center_m' and 'size_m'" in warning.getMessage() and str(path) in warning.getMessage()
    (tmp_path / "none.json").write_text(json.dumps({"target": {"middle": [0.3, 0.05, 0.2]}}))
    assert main(["plan", str(tmp_path / "none.json")]) == 2
    assert "target: expected an object with 'center_m' and 'size_m'" in capsys.readouterr().err


def test_a_perceive_snapshot_is_a_plan_scene(tmp_path, capsys, caplog):
    """The berries perceive writes are the boxes plan reads: a snapshots.jsonl line's target
    and berries make a scene as they are, and plan sees the same boxes."""
    import numpy as np

    from strawpick.runtime.plan_cli import read_scene
    from strawpick.runtime.snapshot_log import snapshot_line
    from strawpick.types import Berry3D, Box3D, Snapshot

    target = Berry3D(Box3D([0.30, 0.05, 0.20], [0.03, 0.03, 0.04]), "ripe", 0.93, 4, np.ones(4))
    unripe = Berry3D(Box3D([0.285, 0.05, 0.16], [0.025, 0.025, 0.025]), "unripe", 0.8)
    ripe = Berry3D(Box3D([0.28, 0.055, 0.1975], [0.025, 0.025, 0.025]), "ripe", 0.75, 7)
    snap = Snapshot(1.5, (target, unripe, ripe), target, obstacles=(unripe, ripe))
    record = json.loads(snapshot_line(0, snap))
    assert set(record["target"]) == {"cls", "track_id", "score", "center_m", "size_m", "box_xyxy"}
    path = tmp_path / "from_perceive.json"
    others = [b for b in record["berries"] if b != record["target"]]
    path.write_text(json.dumps({"target": record["target"], "obstacles": others}))
    read_target, obstacles, _ = read_scene(path)
    for got, berry in zip([read_target, *obstacles], (target, unripe, ripe), strict=True):
        assert got.center.tolist() == berry.box.center.tolist()
        assert got.size.tolist() == berry.box.size.tolist()
    assert not caplog.records
    assert main(["plan", str(path)]) == 0
    from_perceive = json.loads(capsys.readouterr().out)
    assert main(["plan", str(scene(tmp_path))]) == 0
    assert from_perceive == json.loads(capsys.readouterr().out)
