"""hybrid_plus's captured-obstacle recovery in the MuJoCo world: on a cluster scene where the
ring swallows an obstacle, the robot sees it (from its own sensors and views), releases it and
picks the target clean, where the same method with the recovery off cuts with the obstacle in
the gripper. The scene is the cluster suite's episode 17 (seeded); if a change to the world
moves that capture elsewhere, pick another episode where hybrid_plus-no_captured fails on a
captured obstacle. Both run with the closed visual loop off (``-no_loop``): with it,
hybrid_plus-no_captured picks this scene clean, and the recovery is what is tested here."""

import pytest

pytest.importorskip("mujoco")

from strawpick.sim_eval.report import build_report  # noqa: E402
from strawpick.sim_eval.runner import run_episode  # noqa: E402
from strawpick.sim_eval.suites import episode_tasks, load_suite  # noqa: E402

SCENE = 17
ON, OFF = "hybrid_plus-no_loop", "hybrid_plus-no_loop-no_captured"


@pytest.fixture(scope="module")
def records():
    methods = (ON, OFF)
    tasks = episode_tasks(load_suite("cluster"), methods, "oracle", episodes=SCENE + 1)
    return {t.method: run_episode(t) for t in tasks if t.index == SCENE}


@pytest.mark.slow
def test_a_swallowed_obstacle_is_seen_released_and_the_target_picked(records):
    off = records[OFF]
    assert off["error"] is None and not off["outcome"]["success"]
    assert off["outcome"]["detail"].startswith("captured berry")  # the judge's ground truth
    assert off["pick"]["recoveries"] == []
    on = records[ON]
    assert on["error"] is None
    kinds = [x["kind"] for x in on["pick"]["recoveries"]]
    assert kinds and set(kinds) == {"captured"}
    assert "recovery" in on["trace"]["events"] and "recovered" in on["trace"]["events"]
    assert on["outcome"]["success"], on["outcome"]
    report = build_report(list(records.values()), {"methods": list(records)})
    cell = report["methods"][ON]["recoveries"]["captured"]
    assert cell["fired"] == 1 and cell["then_succeeded"]["k"] == 1
    assert report["methods"][OFF]["recoveries"]["captured"]["fired"] == 0


@pytest.mark.slow
def test_a_cut_after_a_recovery_is_judged_where_the_robot_cut():
    """cluster-large episode 57: hybrid_plus without its visual loop rises, finds an obstacle
    in the ring twice, lowers and separates again, and cuts some 10 mm under the tip's earlier
    peak. The judge's stage-3 checkpoint is that cut (the robot's "cut" event), not "the last
    close within 10 mm of the highest tip", which found no close here and filed the pick
    under "other"."""
    (task,) = [
        t
        for t in episode_tasks(load_suite("cluster-large"), (ON,), "oracle", episodes=58)
        if t.index == 57
    ]
    rec = run_episode(task)
    assert rec["error"] is None
    assert [x["kind"] for x in rec["pick"]["recoveries"]][:1] == ["captured"]
    stage3 = next(cp for cp in rec["trace"]["checkpoints"] if cp["name"] == "stage3")
    assert stage3["reached"]
    assert rec["outcome"]["reason"] != "other"
