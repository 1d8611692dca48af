"""Training the appearance descriptor by cosine metric learning (Wojke and Bewley, 2018).

``train_reid(config)`` reads identity folders (a flat ``ROOT/<identity>/`` set, split here by
identity into train and validation, or the split layout of :mod:`strawpick.datasets.reid`),
trains the descriptor with the cosine softmax classifier on P x K batches with Adam, and after
every epoch scores CMC rank-1 / rank-5 and mAP on the held-out validation identities. Each
epoch writes ``last.pt`` (and ``best.pt`` when the validation mAP improves), a CSV row and
TensorBoard scalars; ``resume`` continues from ``last.pt``. With query and gallery folders, the
best checkpoint is scored on them at the end (``test_metrics.json``).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader
from tqdm import tqdm

from strawpick.config import save_yaml, to_mapping
from strawpick.datasets.reid import (
    IdentitySet,
    is_split_layout,
    query_gallery_split,
    read_identity_folders,
    read_reid_splits,
    split_identities,
)
from strawpick.errors import CheckpointError, UsageError
from strawpick.metrics import cmc_map
from strawpick.models.checkpoint import DESCRIPTOR, read_checkpoint_of, write_checkpoint
from strawpick.models.descriptor import CosineSoftmax, Descriptor
from strawpick.train.reid.config import ReidTrainConfig
from strawpick.train.reid.data import CropDataset, PKBatchSampler, augment_batch

CSV_FIELDS = ("epoch", "steps", "loss", "train_acc", "kappa", "rank1", "rank5", "mAP", "seconds")


@dataclass(frozen=True)
class ReidTrainResult:
    history: list[dict[str, float]]
    last: Path
    best: Path
    test_metrics: dict[str, float] | None
    warnings: tuple[str, ...] = ()
    n_valid_identities: int = 0


MIN_VALIDATION_IDENTITIES = 10  # below it rank-1 / mAP say little (chance rank-1 >= 1/10)


def data_warnings(cfg: ReidTrainConfig, n_train: int, n_valid: int) -> list[str]:
    """What makes a re-ID run's figures meaningless: a P larger than the training identities
    (batches silently hold fewer), a validation split of fewer than
    :data:`MIN_VALIDATION_IDENTITIES` identities (or none)."""
    out: list[str] = []
    p = cfg.identities_per_batch
    if p > n_train:
        out.append(
            f"identities_per_batch (--p) {p} > the {n_train} training identities: every batch "
            f"holds all {n_train} ({n_train} x {cfg.crops_per_identity} crops); give --p "
            f"{n_train} or fewer, or more identities"
        )
    if n_valid == 0:
        out.append("no validation identities: rank-1 and mAP are not measured (nan)")
    elif n_valid < MIN_VALIDATION_IDENTITIES:
        out.append(
            f"validation holds {n_valid} identities, fewer than {MIN_VALIDATION_IDENTITIES}: "
            f"its rank-1 and mAP mean nothing (a gallery of {n_valid}: chance rank-1 is "
            f"{1 / n_valid:.2f}); give more identities or a larger validation_fraction"
        )
    return out


def _load_splits(cfg: ReidTrainConfig) -> dict[str, IdentitySet]:
    if is_split_layout(cfg.data):
        return read_reid_splits(cfg.data)
    full = read_identity_folders(cfg.data)
    f = cfg.validation_fraction
    parts = split_identities(full.identities, (1 - f, f, 0.0), np.random.default_rng(cfg.seed))
    return {
        split: IdentitySet(full.root, {n: full.identities[n] for n in parts[key]})
        for split, key in (("train", "train"), ("validation", "validation"))
    }


@torch.no_grad()
def extract_features(
    model: Descriptor, paths: Sequence[Path], device: torch.device, batch_size: int = 128
) -> np.ndarray:
    """(N, D) unit features of crop files, in eval mode."""
    model.eval()
    ds = CropDataset(paths, [0] * len(paths), model.config.input_hw)
    out = []
    for x, _ in DataLoader(ds, batch_size=batch_size):
        out.append(model(x.to(device)).cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, model.config.feature_dim), np.float32)


def evaluate_reid(
    model: Descriptor,
    query: list[tuple[Path, str]],
    gallery: list[tuple[Path, str]],
    device: torch.device,
) -> dict[str, float]:
    """CMC rank-1 / rank-5 and mAP of ``query`` crops searched in ``gallery`` crops."""
    qf = extract_features(model, [p for p, _ in query], device)
    gf = extract_features(model, [p for p, _ in gallery], device)
    return cmc_map(qf, [i for _, i in query], gf, [i for _, i in gallery])


def validation_pairs(
    ids: IdentitySet, max_queries: int
) -> tuple[list[tuple[Path, str]], list[tuple[Path, str]]]:
    """(queries, gallery) of held-out identities: later crops searched among earlier ones."""
    query, gallery = [], []
    for name in sorted(ids.identities):
        crops = ids.identities[name]
        if len(crops) < 2:
            continue
        q, g = query_gallery_split(crops, max_queries)
        query += [(ids.root / p, name) for p in q]
        gallery += [(ids.root / p, name) for p in g]
    return query, gallery


def _train_epoch(
    model: Descriptor,
    classifier: CosineSoftmax,
    optimizer: torch.optim.Optimizer,
    loader: DataLoader,
    generator: torch.Generator,
    cfg: ReidTrainConfig,
    device: torch.device,
    desc: str,
) -> dict[str, float]:
    """One epoch of cosine softmax training -> mean loss and batch accuracy."""
    model.train()
    classifier.train()
    losses, correct, seen = [], 0, 0
    for x, labels in tqdm(loader, desc=desc, disable=not cfg.progress, leave=False):
        x = augment_batch(x.to(device), generator, cfg.flip, cfg.jitter)
        labels = labels.to(device)
        logits = classifier(model(x))
        loss = F.cross_entropy(logits, labels) + classifier.penalty()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
        correct += int((logits.argmax(1) == labels).sum())
        seen += len(labels)
    return {"loss": float(np.mean(losses)), "train_acc": correct / max(seen, 1)}


def _train_loader(
    cfg: ReidTrainConfig, train_set: IdentitySet
) -> tuple[DataLoader, PKBatchSampler, list[str]]:
    """The P x K loader over the training identities, its sampler, and the identity names in
    classifier row order."""
    names = sorted(train_set.identities)
    label_of = {n: i for i, n in enumerate(names)}
    items = train_set.items()
    labels = [label_of[n] for _, n in items]
    p, k = cfg.identities_per_batch, cfg.crops_per_identity
    steps = cfg.steps_per_epoch or max(1, len(items) // (p * k))
    sampler = PKBatchSampler(labels, p, k, steps, cfg.seed)
    dataset = CropDataset([path for path, _ in items], labels, cfg.descriptor.input_hw)
    return DataLoader(dataset, batch_sampler=sampler, num_workers=cfg.workers), sampler, names


def _checkpoint_contents(
    cfg: ReidTrainConfig,
    names: list[str],
    model: Descriptor,
    classifier: CosineSoftmax,
    optimizer: torch.optim.Optimizer,
    history: list[dict[str, float]],
    best_map: float,
) -> dict[str, Any]:
    return {
        "descriptor": to_mapping(cfg.descriptor),
        "train": to_mapping(cfg),
        "identities": names,
        "epoch": int(history[-1]["epoch"]),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "classifier": {k: v.detach().cpu() for k, v in classifier.state_dict().items()},
        "optimizer": optimizer.state_dict(),
        "metrics": {k: float(v) for k, v in history[-1].items()},
        "best_map": float(best_map),
        "history": [{k: float(v) for k, v in r.items()} for r in history],
    }


def train_reid(cfg: ReidTrainConfig) -> ReidTrainResult:
    """Train the descriptor; see the module docstring for what is written under ``cfg.out``."""
    torch.manual_seed(cfg.seed)
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"device {cfg.device!r}: this torch sees no CUDA device")
    device = torch.device(cfg.device)
    splits = _load_splits(cfg)
    loader, sampler, names = _train_loader(cfg, splits["train"])
    valid_set = splits.get("validation", IdentitySet(cfg.data, {}))
    val_query, val_gallery = validation_pairs(valid_set, cfg.max_queries)
    warnings = data_warnings(cfg, len(names), len(valid_set.identities))
    for line in warnings:
        print(f"warning: {line}", file=sys.stderr)
    model = Descriptor(cfg.descriptor).to(device)
    classifier = CosineSoftmax(
        cfg.descriptor.feature_dim, len(names), kappa_init=cfg.kappa_init
    ).to(device)
    optimizer = torch.optim.Adam([*model.parameters(), *classifier.parameters()], lr=cfg.lr)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_yaml(cfg, out / "config.yaml")
    last, best = out / "last.pt", out / "best.pt"
    start, best_map = 1, -1.0
    history: list[dict[str, float]] = []
    if cfg.resume and last.exists():
        start, best_map, history = _resume(last, model, classifier, optimizer, names)
    log_csv = _CsvLog(out / "metrics.csv", after_epoch=start - 1)
    writer = _tensorboard(out / "tensorboard") if cfg.tensorboard else None
    nan_metrics = {"rank1": float("nan"), "rank5": float("nan"), "mAP": float("nan")}
    for epoch in range(start, cfg.epochs + 1):
        t0 = time.perf_counter()
        sampler.set_epoch(epoch)
        generator = torch.Generator().manual_seed(cfg.seed * 100_003 + epoch)
        row: dict[str, float] = {"epoch": epoch, "steps": len(sampler)}
        row |= _train_epoch(
            model, classifier, optimizer, loader, generator, cfg, device, f"epoch {epoch}"
        )
        row["kappa"] = float(classifier.kappa.detach())
        metrics = evaluate_reid(model, val_query, val_gallery, device) if val_query else nan_metrics
        row |= {m: metrics[m] for m in ("rank1", "rank5", "mAP")}
        row["seconds"] = time.perf_counter() - t0
        history.append(row)
        log_csv.write(row)
        if writer is not None:
            for key in ("loss", "train_acc", "kappa", "rank1", "rank5", "mAP"):
                writer.add_scalar(f"reid/{key}", row[key], epoch)
        # without validation identities the best checkpoint is the latest
        improved = np.isnan(row["mAP"]) or row["mAP"] > best_map
        best_map = row["mAP"] if improved and not np.isnan(row["mAP"]) else best_map
        contents = _checkpoint_contents(cfg, names, model, classifier, optimizer, history, best_map)
        write_checkpoint(last, DESCRIPTOR, contents)
        if improved:
            write_checkpoint(best, DESCRIPTOR, contents)
    if writer is not None:
        writer.close()
    test = _test(splits, best, cfg, device, out)
    return ReidTrainResult(history, last, best, test, tuple(warnings), len(valid_set.identities))


def _resume(
    path: Path,
    model: Descriptor,
    classifier: CosineSoftmax,
    optimizer: torch.optim.Optimizer,
    names: list[str],
) -> tuple[int, float, list[dict[str, float]]]:
    data = read_checkpoint_of(path, DESCRIPTOR)
    if data.get("identities") != names:
        raise CheckpointError(
            f"{path}: trained on other identities than the data given; cannot resume"
        )
    model.load_state_dict(data["model"])
    classifier.load_state_dict(data["classifier"])
    optimizer.load_state_dict(data["optimizer"])
    return int(data["epoch"]) + 1, float(data["best_map"]), list(data.get("history", []))


def _test(
    splits: dict[str, IdentitySet],
    best: Path,
    cfg: ReidTrainConfig,
    device: torch.device,
    out: Path,
) -> dict[str, float] | None:
    if "query" not in splits or "gallery" not in splits:
        return None
    model = Descriptor(cfg.descriptor).to(device)
    model.load_state_dict(read_checkpoint_of(best, DESCRIPTOR)["model"])
    metrics = evaluate_reid(model, splits["query"].items(), splits["gallery"].items(), device)
    (out / "test_metrics.json").write_text(json.dumps(metrics, indent=2))
    return metrics


class _CsvLog:
    """metrics.csv, one row per epoch; on resume the rows after ``after_epoch`` are dropped."""

    def __init__(self, path: Path, after_epoch: int) -> None:
        self.path = path
        rows: list[dict[str, Any]] = []
        if path.exists() and after_epoch > 0:
            with path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["epoch"]) <= after_epoch]
        with path.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            w.writeheader()
            w.writerows(rows)

    def write(self, row: dict[str, float]) -> None:
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_FIELDS).writerow({k: row[k] for k in CSV_FIELDS})


def _tensorboard(path: Path) -> Any:
    from torch.utils.tensorboard import SummaryWriter

    return SummaryWriter(str(path))
