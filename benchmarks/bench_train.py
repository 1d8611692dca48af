"""Detector training throughput on the CPU, and the data loader beside it.

1. Training step rate (images/s: forward, darknet loss, backward, SGD) of
   yolov4-tiny-strawberry.cfg at 416 x 416 and 320 x 320, mini-batches of ``--minibatch``
   images with ~25 boxes each, after warm-up steps; 416 is the baseline of the ratio.
2. The training data loader (the cfg's augmentation: HSV, flip, jitter, mosaic) with the
   default workers (TrainConfig.workers) on synthetic 640 x 480 field-like images, measured
   alone (after warm-up, over 10x the steps so prefetching does not flatter it), as images/s
   beside the 416 step rate; goal: loader >= 2 x step rate.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_train.py [--steps 5] [--minibatch 4]
        [--variants [--rounds 2]]

3. With ``--variants``: channels-last memory format and CPU bfloat16 autocast (the loss in fp32),
   alone and together, against fp32 NCHW at 256 and 416, as ratios from interleaved runs.

The two are measured one after the other, each alone on the machine's cores (on a 2-core
machine the loader workers and the training thread would otherwise share them).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from strawpick.datasets import DetectionSet, Sample, write_dataset
from strawpick.datasets.augment import AugmentConfig
from strawpick.datasets.torch_dataset import DetectionTorchDataset
from strawpick.models.cfg import load_cfg
from strawpick.models.darknet import Darknet
from strawpick.train.data import StepBatchSampler, StreamSpec, step_loader
from strawpick.train.detector.config import TrainConfig
from strawpick.train.schedule import make_optimizer, set_lr
from strawpick.train.yolo_loss import YoloLoss

CFG = Path(__file__).resolve().parents[1] / "models" / "cfg" / "yolov4-tiny-strawberry.cfg"


def synthetic_targets(rng: np.random.Generator, batch: int, boxes: int) -> torch.Tensor:
    """(M, 6) [b, cls, cx, cy, w, h] with berry-sized boxes."""
    rows = []
    for b in range(batch):
        wh = rng.uniform(0.03, 0.15, size=(boxes, 2))
        c = rng.uniform(0.1, 0.9, size=(boxes, 2))
        cls = rng.integers(0, 2, size=(boxes, 1))
        rows.append(np.concatenate([np.full((boxes, 1), b), cls, c, wh], 1))
    return torch.tensor(np.concatenate(rows), dtype=torch.float32)


#: The CPU variants of a training step measured beside the baseline (fp32, NCHW).
VARIANTS = ("fp32", "channels-last", "bf16", "channels-last+bf16")


def step_rate(
    size: int, minibatch: int, steps: int, warmup: int = 2, variant: str = "fp32"
) -> float:
    """Training images per second of yolov4-tiny-strawberry at ``size`` x ``size``.

    ``variant``: ``channels-last`` (model and input in NHWC memory format), ``bf16`` (CPU
    autocast to bfloat16 for the network; the darknet loss stays fp32), or both."""
    torch.manual_seed(0)
    model = Darknet(load_cfg(CFG)).train()
    last = "channels-last" in variant
    if last:
        model = model.to(memory_format=torch.channels_last)
    loss_fn = YoloLoss(model.heads)
    opt = make_optimizer(model, 0.949, 0.0005)
    set_lr(opt, 1e-4)
    rng = np.random.default_rng(0)
    x = torch.rand(minibatch, 3, size, size)
    if last:
        x = x.contiguous(memory_format=torch.channels_last)
    targets = synthetic_targets(rng, minibatch, 25)
    bf16 = torch.autocast("cpu", dtype=torch.bfloat16, enabled="bf16" in variant)
    t0 = 0.0
    for k in range(warmup + steps):
        if k == warmup:
            t0 = time.perf_counter()
        opt.zero_grad()
        with bf16:
            out = model(x)
        loss = loss_fn([o.float() for o in out], targets, (size, size))
        (loss.total / minibatch).backward()
        opt.step()
    return steps * minibatch / (time.perf_counter() - t0)


def variant_rates(size: int, minibatch: int, steps: int, rounds: int) -> dict[str, float]:
    """Each variant's best rate over ``rounds`` interleaved runs (the host's load changes
    slowly; interleaving and taking the best makes the ratios comparable)."""
    best = dict.fromkeys(VARIANTS, 0.0)
    for _ in range(rounds):
        for v in VARIANTS:
            best[v] = max(best[v], step_rate(size, minibatch, steps, variant=v))
    return best


def write_field_images(root: Path, n: int, rng: np.random.Generator) -> DetectionSet:
    """``n`` 640 x 480 images with ~25 red / green ellipses each, as a YOLO dataset."""
    (root / "images").mkdir(parents=True)
    samples = []
    for k in range(n):
        image = rng.integers(40, 140, size=(480, 640, 3), dtype=np.uint8)
        image = cv2.GaussianBlur(image, (0, 0), 3)
        boxes, classes = [], []
        for _ in range(25):
            rx, ry = int(rng.integers(10, 30)), int(rng.integers(12, 36))
            cx, cy = int(rng.integers(rx, 640 - rx)), int(rng.integers(ry, 480 - ry))
            cls = int(rng.integers(2))
            cv2.ellipse(
                image,
                (cx, cy),
                (rx, ry),
                0,
                0,
                360,
                (30, 30, 220) if cls == 0 else (40, 200, 40),
                -1,
            )
            boxes.append([cx - rx, cy - ry, cx + rx, cy + ry])
            classes.append(cls)
        name = f"images/{k:04d}.jpg"
        cv2.imwrite(str(root / name), image)
        samples.append(Sample(name, 640, 480, np.array(boxes, float), np.array(classes)))
    ds = DetectionSet(root, ("ripe", "unripe"), tuple(samples))
    write_dataset(ds, root, "yolo")
    return ds


def loader_rate(ds: DetectionSet, size: int, minibatch: int, batches: int, workers: int) -> float:
    """Images per second the training loader delivers (augmented, mosaic) with ``workers``."""
    cfg = load_cfg(CFG)
    aug = AugmentConfig.from_net(cfg.net, cfg.yolo_layers[-1])
    tds = DetectionTorchDataset(ds, size, size, aug, seed=0)
    spec = StreamSpec(len(ds.samples), minibatch, 1)
    warm = max(2, workers)
    sampler = StepBatchSampler(spec, 0, batches + warm, (size, size), batches + warm, 0.0)
    it = iter(step_loader(tds, sampler, workers))
    for _ in range(warm):  # worker start-up is not the steady state
        next(it)
    t0 = time.perf_counter()
    for _ in range(batches):
        next(it)
    return batches * minibatch / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--minibatch", type=int, default=4)
    parser.add_argument("--images", type=int, default=24)
    parser.add_argument(
        "--variants", action="store_true", help="also channels-last and bf16 at 256 and 416"
    )
    parser.add_argument("--rounds", type=int, default=2, help="interleaved rounds of variants")
    args = parser.parse_args()
    torch.set_num_threads(max(1, torch.get_num_threads()))
    if args.variants:
        print(f"CPU training variants, best of {args.rounds} interleaved rounds:")
        for size in (256, 416):
            rates_v = variant_rates(size, args.minibatch, args.steps, args.rounds)
            for v, r in rates_v.items():
                print(f"  {size} x {size} {v:20s} {r:6.2f} images/s   {r / rates_v['fp32']:.2f}x")
    rates = {s: step_rate(s, args.minibatch, args.steps) for s in (416, 320)}
    print(
        f"training step rate, yolov4-tiny-strawberry, mini-batch {args.minibatch}, "
        f"{torch.get_num_threads()} threads:"
    )
    for s, r in rates.items():
        print(f"  {s} x {s}: {r:6.2f} images/s   ratio to 416: {r / rates[416]:.2f}x")
    workers = TrainConfig.__dataclass_fields__["workers"].default
    with tempfile.TemporaryDirectory() as tmp:
        ds = write_field_images(Path(tmp) / "data", args.images, np.random.default_rng(0))
        lr = loader_rate(ds, 416, args.minibatch, 10 * args.steps, workers)
    print(f"data loader at 416 (augmentation + mosaic, {workers} workers): {lr:6.2f} images/s")
    ratio = lr / rates[416]
    verdict = "ok" if ratio >= 2 else "BELOW GOAL"
    print(f"  loader / step rate at 416: {ratio:.2f}x (goal >= 2x: {verdict})")


if __name__ == "__main__":
    main()
