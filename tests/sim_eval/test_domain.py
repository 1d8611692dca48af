"""Domain randomisation of synthetic data: labels stay exact, factors switch off one by one, the
robot domain is unchanged, every image-space factor changes the pixels it claims to."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from strawpick.datasets import read_dataset
from strawpick.sim_eval import domain as dr
from strawpick.sim_eval.rig import CameraConfig
from strawpick.sim_eval.scenario import ScenarioConfig, generate
from strawpick.sim_eval.synth import SynthConfig, synthesise
from strawpick.sim_eval.world import World, WorldConfig

WIDE = SynthConfig(images=4, frames_per_scene=2, sequences=0, reid=False, seed=7, domain="wide")


def test_unknown_factor_is_refused_with_the_choices() -> None:
    with pytest.raises(ValueError, match="unknown domain factor.*'glare'.*viewpoint"):
        SynthConfig(domain_off=("glare",))


def test_wide_domain_keeps_the_robot_scenes_labels_and_changes_the_pixels(tmp_path: Path) -> None:
    robot = replace(WIDE, domain="robot")
    synthesise(robot, tmp_path / "robot", progress=False)
    synthesise(WIDE, tmp_path / "wide", progress=False)
    r = read_dataset(tmp_path / "robot" / "detection" / "yolo")
    w = read_dataset(tmp_path / "wide" / "detection" / "yolo")
    assert len(w.samples) == 4 and sum(len(s.classes) for s in w.samples) > 0
    for s in w.samples:  # every box inside its image, with a width and a height
        b = s.boxes_xyxy
        assert np.all(b[:, 2] > b[:, 0]) and np.all(b[:, 3] > b[:, 1])
        assert np.all(b[:, :2] >= 0) and np.all(b[:, 2] <= s.width) and np.all(b[:, 3] <= s.height)
    # all factors off: the wide domain is the robot domain, byte for byte (its draws come from
    # a stream of their own, so the robot domain's scenes, jitter and motions are untouched)
    synthesise(replace(WIDE, domain_off=dr.FACTORS), tmp_path / "off", progress=False)
    images = [
        sorted((tmp_path / d / "detection" / "yolo" / "images").glob("*.jpg"))
        for d in ("robot", "off")
    ]
    assert [p.read_bytes() for p in images[0]] == [p.read_bytes() for p in images[1]]
    wide = sorted((tmp_path / "wide" / "detection" / "yolo" / "images").glob("*.jpg"))
    assert [p.read_bytes() for p in wide] != [p.read_bytes() for p in images[0]]
    assert len(r.samples) == 4


def test_a_factor_switched_off_leaves_the_other_draws_unchanged() -> None:
    """A draw consumes one number whether it fires or not: ablations compare like with like."""
    on, off = dr.Draw("wide", frozenset()), dr.Draw("wide", frozenset({"sun"}))
    r1, r2 = np.random.default_rng(3), np.random.default_rng(3)
    a = [on.fires(r1, f) for f in dr.FACTORS * 20]
    b = [off.fires(r2, f) for f in dr.FACTORS * 20]
    for i, f in enumerate(dr.FACTORS * 20):
        assert b[i] == (a[i] and f != "sun")
    assert not any(dr.Draw("robot", frozenset()).fires(r1, f) for f in dr.FACTORS * 5)


def _image() -> tuple[np.ndarray, np.ndarray]:
    rgb = np.full((60, 80, 3), 120, np.uint8)
    seg = np.full((60, 80), -1, np.int32)
    seg[10:40, 20:50] = 5  # a berry's fruit
    rgb[10:40, 20:50] = (200, 30, 30)
    seg[45:, :] = 2  # the floor
    return rgb, seg


class _Only(dr.Draw):
    def __init__(self, factor: str) -> None:
        super().__init__("wide", frozenset(set(dr.FACTORS) - {factor}))

    def fires(self, rng: np.random.Generator, factor: str) -> bool:
        rng.random()
        return factor not in self.off


def test_background_replaces_the_surroundings_only() -> None:
    rgb, seg = _image()
    out, quality = dr.apply(_Only("background"), np.random.default_rng(0), rgb, seg, {2}, [5])
    np.testing.assert_array_equal(out[seg == 5], rgb[seg == 5])
    assert np.abs(out[seg != 5].astype(int) - 120).mean() > 5 and quality is None


def test_texture_changes_the_fruit_only() -> None:
    rgb, seg = _image()
    out, _ = dr.apply(_Only("texture"), np.random.default_rng(0), rgb, seg, {2}, [5])
    np.testing.assert_array_equal(out[seg != 5], rgb[seg != 5])
    assert (np.abs(out[seg == 5].astype(int) - rgb[seg == 5]).sum(axis=1) > 10).mean() > 0.02


def test_noise_sets_a_jpeg_quality_in_range_and_colour_changes_exposure() -> None:
    rgb, seg = _image()
    _, quality = dr.apply(_Only("noise"), np.random.default_rng(1), rgb, seg, set(), [5])
    assert quality is not None and 35 <= quality <= 90
    out, _ = dr.apply(_Only("colour"), np.random.default_rng(1), rgb, seg, set(), [5])
    assert not np.array_equal(out, rgb)


def test_viewpoint_keeps_the_look_at_point_in_front_at_the_drawn_distance() -> None:
    cam = CameraConfig()
    for seed in range(20):
        moved = dr.camera(_Only("viewpoint"), np.random.default_rng(seed), cam)
        d = np.linalg.norm(np.subtract(moved.position, cam.look_at))
        assert 0.15 - 1e-9 <= d <= 0.60 + 1e-9
        assert np.linalg.norm(np.subtract(moved.look_at, cam.look_at)) < 0.01


def test_shape_factor_draws_wider_berries_and_sun_adds_a_shadow_light() -> None:
    rng = np.random.default_rng(0)
    cfg = dr.scenario_config(_Only("shape"), rng, ScenarioConfig())
    assert cfg.berry_aspect == (0.75, 1.25)
    scn = generate("cluster", 3, cfg)
    ratios = [b.width / b.length for b in scn.berries]
    assert max(ratios) <= 1.25 and min(ratios) >= 0.75
    lit = dr.lighting(_Only("sun"), rng, scn)
    assert lit.light.sun_intensity >= 0.3 and lit.light.sun_dir[2] < 0
    xml = World(lit, WorldConfig(settle_s=0.0)).xml
    assert 'name="sun"' in xml and 'castshadow="true"' in xml and 'shadowsize="2048"' in xml
    assert 'name="sun"' not in World(scn, WorldConfig(settle_s=0.0)).xml
