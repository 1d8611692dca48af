"""The judge on recorded ground-truth traces: Table 1 steps and Table 2 reasons."""

from dataclasses import replace

import pytest

from strawpick.sim_eval.judge import (
    REASONS,
    BerryTruth,
    Checkpoint,
    JudgeConfig,
    Look,
    Trace,
    judge,
)

TARGET = 0


def _berries(*layers):
    out = [BerryTruth(TARGET, "ripe", None, 0.0, False, 1.0)]
    for i, layer in enumerate(layers, start=1):
        out.append(BerryTruth(i, "unripe", layer, 0.03, False, 1.0))
    return tuple(out)


def _cp(name, t, **kw):
    base = dict(
        captured=(), target_inside=True, target_speed=0.0, target_rise=0.0, target_moved=0.0
    )
    base.update(kw)
    return Checkpoint(name=name, t=t, **base)


def _good(*layers) -> Trace:
    ids = tuple(range(len(layers) + 1))
    return Trace(
        target_id=TARGET,
        berries=_berries(*layers),
        looks=(Look(0.1, 0.004, False, ids), Look(2.0, 0.004, False, ids)),
        checkpoints=(_cp("stage1", 3.0), _cp("stage2", 5.0), _cp("stage3", 6.0)),
        cut=True,
        held=True,
        t_start=0.0,
        t_end=7.5,
    )


def test_a_clean_pick_succeeds_at_every_step():
    o = judge(_good("bottom", "central", "top"))
    assert o.success and o.failed_step is None and o.reason is None
    assert all(o.steps.values())
    assert o.obstacles == {"bottom": 1, "central": 1, "top": 1}
    assert o.cycle_time == pytest.approx(7.5)


def test_localisation_error_fails_before_separation_by_occlusion_or_calibration():
    t = _good("central")
    bad = replace(t, looks=(Look(0.1, 0.03, False, (0, 1)),))
    o = judge(bad)
    assert o.failed_step == "before_separation" and o.reason == "occlusion"
    assert o.steps["stage1"] is None  # not reached
    assert judge(replace(bad, calibration_error=0.01)).reason == "calibration"
    occluded = replace(
        bad,
        calibration_error=0.01,
        berries=(replace(bad.berries[0], visible=0.5), *bad.berries[1:]),
    )
    assert judge(occluded).reason == "occlusion"
    never = replace(bad, looks=(Look(0.1, None, False, (1,)),))
    assert judge(never).reason == "target_undetected"


@pytest.mark.parametrize(
    ("stage", "layer", "looks_detected", "reason"),
    [
        ("stage1", "bottom", (0,), "undetected"),  # never seen
        ("stage2", "central", (0, 1), "inaccurate_drag"),  # seen, planned for, still captured
        ("stage1", "bottom", (0, 1), "difficult"),
    ],
)
def test_captured_obstacle_reasons(stage, layer, looks_detected, reason):
    t = _good(layer)
    t = replace(t, looks=tuple(replace(lk, detected=looks_detected) for lk in t.looks))
    cps = tuple(replace(c, captured=(1,)) if c.name == stage else c for c in t.checkpoints)
    o = judge(replace(t, checkpoints=cps))
    assert o.failed_step == stage and o.reason == reason and o.reason in REASONS


def test_disconnected_detection_and_one_push():
    t = _good("central")
    looks = (Look(0.1, 0.004, False, (0, 1)), Look(4.0, 0.004, False, (0,)))
    cps = (_cp("stage1", 3.0), _cp("stage2", 5.0, captured=(1,)), _cp("stage3", 6.0))
    assert judge(replace(t, looks=looks, checkpoints=cps)).reason == "disconnected"
    hidden_inside = (Look(0.1, 0.004, False, (0, 1)), Look(4.0, 0.004, False, (0,), inside=(1,)))
    o = judge(replace(t, looks=hidden_inside, checkpoints=cps))
    assert o.reason != "disconnected"  # unseen only once it was inside the gripper
    cps = (_cp("stage1", 3.0, captured=(1,), in_layer=(1,)),) + cps[1:]
    o = judge(replace(t, checkpoints=cps))
    assert (o.failed_step, o.reason) == ("stage1", "one_push")


def test_missed_target_reasons():
    t = _good("bottom")

    def at1(**kw):
        cps = (_cp("stage1", 3.0, target_inside=False, **kw),) + t.checkpoints[1:]
        return judge(replace(t, checkpoints=cps))

    assert at1(target_speed=0.2).reason == "latency"
    assert at1(target_rise=0.02).reason == "pushed_up"
    stale = replace(t, looks=(t.looks[0], Look(2.0, None, True, (1,))))
    cps = (_cp("stage1", 3.0, target_inside=False, target_moved=0.03),) + t.checkpoints[1:]
    assert judge(replace(stale, checkpoints=cps)).reason == "not_updated"


def test_dense_layer_and_close_obstacle_are_difficult():
    t = _good("central", "central", "central")
    cps = (_cp("stage1", 3.0), _cp("stage2", 5.0, captured=(2,)), _cp("stage3", 6.0))
    assert judge(replace(t, checkpoints=cps)).reason == "difficult"


def test_stopped_episode_and_detachment_failures():
    t = _good("top")
    stopped = replace(
        t,
        checkpoints=t.checkpoints[:2] + (_cp("stage3", 9.0, reached=False, target_inside=True),),
        events=("arm_limit",),
    )
    o = judge(stopped)
    assert (o.failed_step, o.reason) == ("stage3", "other")
    assert judge(replace(t, cut=False)).reason == "failed_cut"
    o = judge(replace(t, clamped_other=(1,)))
    assert (o.failed_step, o.reason) == ("detachment", "other_peduncle")
    assert judge(replace(t, checkpoints=t.checkpoints[:1])).failed_step == "stage2"


def test_trace_round_trips_through_json():
    import json

    t = replace(_good("bottom", "top"), events=("skip",), clamped_other=(2,))
    back = Trace.from_json(json.loads(json.dumps(t.to_json())))
    assert back == t
    assert judge(back) == judge(t)


def test_judge_config_is_validated():
    with pytest.raises(ValueError, match="localisation_tol"):
        JudgeConfig(localisation_tol=0.0)
