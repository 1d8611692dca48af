"""Domain randomisation for synthetic detection data: what real photos vary in and the robot's
own camera does not.

``strawpick data synth --domain wide`` draws, per scene or per image, each factor below with its
stated probability (a draw that does not fire leaves that factor as the robot's camera has it, so
a good share of the images stays the robot's own view). ``--domain-off NAME ...`` switches
factors off one by one, for ablations. The ranges are set from what real field photos show, not
tuned on any evaluation:

========== ===== ==================================================================================
factor     p     what and why
========== ===== ==================================================================================
viewpoint  0.6   camera around the scene's look-at point: elevation -50..+55 deg (from below the
                 table, level, from above as a hand-held phone does), azimuth +-40 deg, distance
                 0.15-0.60 m (a berry from 15 px to half the image wide); roll +-15 deg
shape      0.5   berry width / length 0.75-1.25 instead of 0.75-0.95 (real ripe berries are often
                 as wide as long; field photos' ripe boxes have a median h/w of 0.71)
leaves     0.5   up to 14 occluding leaves instead of 2-8
sun        0.5   a directional sunlight with shadows (intensity 0.3-1.1, from any direction above
                 the horizon), the LED panel dimmed to 0.3-1.0 of its drawn intensity
background 0.5   the tunnel, floor, gutter and sky replaced by a procedural texture: soil, sand,
                 white or black plastic sheet, sky, green clutter, coloured blocks (clothing,
                 crates); the plant and the robot stay rendered
texture    0.8   per berry: achenes (small yellow-brown seeds, 25-60 per visible cm^2 of fruit)
                 and a specular highlight
colour     0.7   exposure x 2^U(-1.2, 0.8), white balance x U(0.8, 1.2) per channel, gamma
                 U(0.8, 1.25)
blur       0.4   motion blur (3-11 px, any direction) or defocus (Gaussian sigma 0.6-2.0 px)
noise      0.5   sensor noise (sigma 2-8 DN) and JPEG quality 35-90
========== ===== ==================================================================================

Boxes are computed from the segmentation render before any image-space change, and none of the
image-space changes moves a pixel, so the labels stay exact (blur only softens edges).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import cv2
import numpy as np

from strawpick.sim_eval.rig import CameraConfig
from strawpick.sim_eval.scenario import LightSpec, Scenario, ScenarioConfig

#: Every factor, in the order the image-space ones are applied.
FACTORS = (
    "viewpoint",
    "shape",
    "leaves",
    "sun",
    "background",
    "texture",
    "colour",
    "blur",
    "noise",
)
#: The probability of each factor in ``wide`` data (see the module docstring for the reasons).
PROBABILITY = {
    "viewpoint": 0.6,
    "shape": 0.5,
    "leaves": 0.5,
    "sun": 0.5,
    "background": 0.5,
    "texture": 0.8,
    "colour": 0.7,
    "blur": 0.4,
    "noise": 0.5,
}
#: Geoms that are the surroundings, not the plant or the robot (background replacement).
SURROUNDINGS = ("floor", "tunnel_back", "tunnel_roof", "gutter", "growbag")

Domain = Literal["robot", "wide"]


@dataclass(frozen=True)
class Draw:
    """Which factors fire for one scene (the image-space ones are drawn again per image)."""

    domain: Domain
    off: frozenset[str]

    def fires(self, rng: np.random.Generator, factor: str) -> bool:
        """One draw of ``factor`` (always consumes one random number, so that switching a
        factor off leaves the other factors' draws unchanged)."""
        u = rng.random()
        return self.domain == "wide" and factor not in self.off and u < PROBABILITY[factor]


def check_factors(names: tuple[str, ...]) -> None:
    unknown = sorted(set(names) - set(FACTORS))
    if unknown:
        raise ValueError(f"unknown domain factor(s) {unknown}; choose from {', '.join(FACTORS)}")


def scenario_config(draw: Draw, rng: np.random.Generator, base: ScenarioConfig) -> ScenarioConfig:
    """The scene generator's config: wider berries and more leaves when those factors fire."""
    shape, leaves = draw.fires(rng, "shape"), draw.fires(rng, "leaves")
    n_leaves = int(rng.integers(2, 15))
    cfg = base
    if shape:
        cfg = replace(cfg, berry_aspect=(0.75, 1.25))
    if leaves:
        cfg = replace(cfg, n_leaves=n_leaves)
    return cfg


def lighting(draw: Draw, rng: np.random.Generator, scn: Scenario) -> Scenario:
    """The scene with sunlight and shadows when ``sun`` fires."""
    fires = draw.fires(rng, "sun")
    azimuth, elevation = rng.uniform(0, 2 * np.pi), rng.uniform(np.radians(20), np.radians(85))
    direction = (
        float(np.cos(elevation) * np.cos(azimuth)),
        float(np.cos(elevation) * np.sin(azimuth)),
        float(-np.sin(elevation)),
    )
    sun, dim = float(rng.uniform(0.3, 1.1)), float(rng.uniform(0.3, 1.0))
    if not fires:
        return scn
    light: LightSpec = replace(
        scn.light, intensity=scn.light.intensity * dim, sun_intensity=sun, sun_dir=direction
    )
    return replace(scn, light=light)


def camera(draw: Draw, rng: np.random.Generator, cam: CameraConfig) -> CameraConfig:
    """The camera around the scene's look-at point when ``viewpoint`` fires, else ``cam``."""
    fires = draw.fires(rng, "viewpoint")
    elevation = np.radians(rng.uniform(-50.0, 55.0))
    azimuth = np.radians(rng.uniform(-40.0, 40.0))
    distance = float(rng.uniform(0.15, 0.60))
    roll = np.radians(rng.uniform(-15.0, 15.0))
    if not fires:
        return cam
    target = np.asarray(cam.look_at, float)
    back = np.array(
        [
            np.sin(azimuth) * np.cos(elevation),
            -np.cos(azimuth) * np.cos(elevation),
            np.sin(elevation),
        ]
    )
    position = target + distance * back
    # roll: tilt the look-at point sideways a little, which turns the image about its axis
    side = np.cross(back, [0.0, 0.0, 1.0])
    side /= max(float(np.linalg.norm(side)), 1e-9)
    look_at = target + side * np.tan(roll) * 0.02
    return replace(cam, position=tuple(position.tolist()), look_at=tuple(look_at.tolist()))


def _noise_field(rng: np.random.Generator, h: int, w: int, scale: int) -> np.ndarray:
    """(h, w) smooth noise in 0..1 (random cells blown up with cubic interpolation)."""
    cells = rng.random((max(2, h // scale), max(2, w // scale))).astype(np.float32)
    field = cv2.resize(cells, (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(field, 0.0, 1.0)


def background_texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """(h, w, 3) float 0..255: one of soil, sand, plastic, sky, green clutter, coloured blocks."""
    kind = int(rng.integers(6))
    fine, coarse = _noise_field(rng, h, w, 4), _noise_field(rng, h, w, 48)
    if kind in (0, 1):  # soil (dark brown) or sand (beige), grainy
        base = np.array([95, 70, 50]) if kind == 0 else np.array([200, 180, 140])
        tone = 0.55 + 0.3 * coarse + 0.3 * fine
        return base * rng.uniform(0.7, 1.2) * tone[..., None]
    if kind == 2:  # plastic sheet, white or black, with folds (low-frequency shading)
        level = rng.uniform(200, 245) if rng.random() < 0.5 else rng.uniform(20, 60)
        return np.repeat((level * (0.75 + 0.4 * coarse))[..., None], 3, axis=2)
    if kind == 3:  # sky: a vertical gradient, clouds as soft noise
        top, bottom = np.array([90, 140, 215]), np.array([190, 210, 235])
        t = np.linspace(0.0, 1.0, h)[:, None, None]
        sky = top * (1 - t) + bottom * t
        return sky + 50.0 * np.clip(coarse - 0.5, 0, 1)[..., None]
    if kind == 4:  # green clutter: leaves and weeds out of focus
        green = np.array([50, 110, 40]) * rng.uniform(0.6, 1.3)
        return green * (0.4 + 0.9 * coarse * fine)[..., None]
    # coloured blocks: clothing, crates, signs
    out = np.empty((h, w, 3))
    out[:] = rng.uniform(40, 220, 3)
    for _ in range(int(rng.integers(3, 9))):
        x0, y0 = int(rng.integers(w)), int(rng.integers(h))
        x1, y1 = x0 + int(rng.integers(w // 8, w // 2)), y0 + int(rng.integers(h // 8, h // 2))
        out[y0:y1, x0:x1] = rng.uniform(20, 235, 3)
    return out * (0.8 + 0.3 * coarse)[..., None]


def _texture_berry(rng: np.random.Generator, img: np.ndarray, mask: np.ndarray) -> None:
    """Achenes and one specular highlight on the berry's visible pixels ``mask`` (in place)."""
    ys, xs = np.nonzero(mask)
    if len(ys) < 12:
        return
    area = len(ys)
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    size = max(x1 - x0, y1 - y0) + 1
    n = int(area * rng.uniform(0.004, 0.012))
    picks = rng.integers(0, area, n)
    seed_colour = np.array([190, 160, 60]) * rng.uniform(0.5, 1.0)
    r = max(1, int(round(size / 45)))
    layer = img.copy()
    for k in picks:
        cv2.circle(layer, (int(xs[k]), int(ys[k])), r, seed_colour.tolist(), -1)
    blend = rng.uniform(0.35, 0.8)
    img[mask] = (img[mask] * (1 - blend) + layer[mask] * blend).astype(img.dtype)
    # a specular highlight: a soft white spot in the upper part of the fruit
    cx = rng.uniform(x0 + 0.2 * (x1 - x0), x0 + 0.8 * (x1 - x0))
    cy = rng.uniform(y0 + 0.15 * (y1 - y0), y0 + 0.5 * (y1 - y0))
    sigma = size * rng.uniform(0.04, 0.12)
    yy, xx = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
    spot = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma**2)) * rng.uniform(0.3, 0.8)
    sub = img[y0 : y1 + 1, x0 : x1 + 1]
    m = mask[y0 : y1 + 1, x0 : x1 + 1]
    sub[m] = (sub[m] + (255.0 - sub[m]) * spot[m][:, None]).astype(img.dtype)


def _motion_kernel(rng: np.random.Generator) -> np.ndarray:
    length = int(rng.integers(3, 12))
    k: np.ndarray = np.zeros((length, length), np.float32)
    k[length // 2, :] = 1.0
    rot = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), rng.uniform(0, 180), 1.0)
    k = cv2.warpAffine(k, rot, (length, length))
    return k / max(float(k.sum()), 1e-6)


def apply(
    draw: Draw,
    rng: np.random.Generator,
    rgb: np.ndarray,
    segmentation: np.ndarray,
    surroundings: set[int],
    fruits: list[int],
) -> tuple[np.ndarray, int | None]:
    """The image-space factors on one (H, W, 3) uint8 RGB frame; returns the new frame and the
    JPEG quality to write it with (None: the dataset's own). ``surroundings``: geom ids of the
    tunnel, floor and gutter; ``fruits``: the berries' fruit geom ids."""
    fires = {f: draw.fires(rng, f) for f in ("background", "texture", "colour", "blur", "noise")}
    img: np.ndarray = rgb.astype(np.float32)
    h, w = segmentation.shape
    if fires["background"]:
        bg = (segmentation == -1) | np.isin(segmentation, list(surroundings))
        img[bg] = background_texture(rng, h, w)[bg]
    if fires["texture"]:
        for g in fruits:
            mask = segmentation == g
            if mask.any():
                _texture_berry(rng, img, mask)
    if fires["colour"]:
        gain = 2.0 ** rng.uniform(-1.2, 0.8) * rng.uniform(0.8, 1.2, 3)
        gamma = rng.uniform(0.8, 1.25)
        img = 255.0 * np.clip(img * gain / 255.0, 0.0, 1.0) ** gamma
    if fires["blur"]:
        if rng.random() < 0.5:
            img = cv2.filter2D(img, -1, _motion_kernel(rng))
        else:
            img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.6, 2.0))
    quality = None
    if fires["noise"]:
        img = img + rng.normal(0.0, rng.uniform(2.0, 8.0), img.shape)
        quality = int(rng.integers(35, 91))
    return np.clip(img, 0, 255).astype(np.uint8), quality
