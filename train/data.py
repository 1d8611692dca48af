"""The training data stream: which images each optimiser step sees, at which network size.

Everything is a function of (seed, step), so that a resumed run, a run with a different number
of loader workers, and a DDP run on several processes see the same images in the same
mini-batches:

- the images of step ``s`` are positions ``s * batch .. (s + 1) * batch - 1`` of an endless
  stream made of one seeded permutation of the training set per epoch;
- the ``subdivisions`` mini-batches of a step are consecutive slices of those; process ``r`` of
  ``world`` takes mini-batches ``r, r + world, ...`` (so ``subdivisions`` must be a multiple of
  the number of processes, and every mini-batch - the batch-norm batch - is the same as on one
  process);
- every image is augmented by :class:`strawpick.datasets.torch_dataset.DetectionTorchDataset`
  from ``(seed, epoch, index)``;
- multi-scale (darknet ``random=1``): every 10 steps the network size is redrawn from
  ``(seed, step // 10)`` the way darknet's ``train_detector`` draws it (``rand_scale(1.4)`` of
  the cfg size, in multiples of 32, the largest size for the first and the last 100 steps).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch

from strawpick.datasets.torch_dataset import DetectionTorchDataset, collate_fn

RESIZE_STEP = 32


@dataclass(frozen=True)
class StreamSpec:
    """The shape of the stream: images, images per step, mini-batches, processes."""

    n_images: int
    batch: int
    subdivisions: int
    world: int = 1
    rank: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.batch % self.subdivisions:
            raise ValueError(
                f"batch={self.batch} is not a multiple of subdivisions={self.subdivisions}"
            )
        if self.subdivisions % self.world:
            raise ValueError(
                f"subdivisions={self.subdivisions} (mini-batches per step) is not a multiple of "
                f"the {self.world} training processes; set subdivisions to a multiple of it"
            )

    @property
    def minibatch(self) -> int:
        return self.batch // self.subdivisions

    @property
    def local_minibatches(self) -> int:
        return self.subdivisions // self.world

    def steps_per_epoch(self) -> int:
        return -(-self.n_images // self.batch)


def _permutation(seed: int, epoch: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED, epoch]))
    return rng.permutation(n)


def step_images(spec: StreamSpec, step: int) -> list[tuple[int, int]]:
    """(image index, epoch) of the ``batch`` images of optimiser step ``step``."""
    out = []
    perms: dict[int, np.ndarray] = {}
    for p in range(step * spec.batch, (step + 1) * spec.batch):
        epoch, pos = divmod(p, spec.n_images)
        if epoch not in perms:
            perms[epoch] = _permutation(spec.seed, epoch, spec.n_images)
        out.append((int(perms[epoch][pos]), epoch))
    return out


def _rand_scale(rng: np.random.Generator, s: float) -> float:
    scale = float(rng.uniform(1.0, s))
    return scale if rng.integers(2) else 1.0 / scale


def network_size(
    base_wh: tuple[int, int], step: int, max_steps: int, seed: int, random: float
) -> tuple[int, int]:
    """darknet's multi-scale network size for ``step`` (``random`` = the [yolo] value; 0: off)."""
    if not random:
        return base_wh
    coef = 1.4 if random == 1.0 else float(random)
    w0, h0 = base_wh

    def snap(scale: float, v: int) -> int:
        return max(RESIZE_STEP, int(round(scale * v / RESIZE_STEP + 1)) * RESIZE_STEP)

    period = step // 10
    if period == 0 or step >= max_steps - 100:
        return snap(coef, w0), snap(coef, h0)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x51E, period]))
    scale = _rand_scale(rng, coef)
    w, h = snap(scale, w0), snap(scale, h0)
    if scale < 1 and (w > w0 or h > h0):
        return base_wh
    return w, h


class StepBatchSampler(torch.utils.data.Sampler[list[tuple[int, int, int, int]]]):
    """This process's mini-batches of ``(index, epoch, net_w, net_h)`` for steps
    ``start .. stop - 1``, in order (``local_minibatches`` per step)."""

    def __init__(
        self,
        spec: StreamSpec,
        start: int,
        stop: int,
        base_wh: tuple[int, int],
        max_steps: int,
        random: float,
    ) -> None:
        self.spec, self.start, self.stop = spec, start, stop
        self.base_wh, self.max_steps, self.random = base_wh, max_steps, random

    def __len__(self) -> int:
        return max(0, self.stop - self.start) * self.spec.local_minibatches

    def __iter__(self) -> Iterator[list[tuple[int, int, int, int]]]:
        s, mb = self.spec, self.spec.minibatch
        for step in range(self.start, self.stop):
            w, h = network_size(self.base_wh, step, self.max_steps, s.seed, self.random)
            images = step_images(s, step)
            for k in range(s.rank, s.subdivisions, s.world):
                yield [(i, e, w, h) for i, e in images[k * mb : (k + 1) * mb]]


def step_loader(
    tds: DetectionTorchDataset, sampler: StepBatchSampler, workers: int
) -> torch.utils.data.DataLoader:
    """A loader of (images (b, 3, H, W), targets (M, 6)) mini-batches in the sampler's order."""
    return torch.utils.data.DataLoader(
        tds,
        batch_sampler=sampler,
        collate_fn=collate_fn,
        num_workers=workers,
        persistent_workers=False,
        prefetch_factor=4 if workers else None,
    )
