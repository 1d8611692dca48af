"""Train an embedding head (:mod:`strawpick.models.embedding_head`) on a frozen detector.

Data: MOTChallenge sequences with ground-truth identities (``strawpick data synth
--sequences N``, or a team's own labelled videos). Every frame goes through the detector's ONNX
file on ONNX Runtime, exactly as on the robot, with the source tensor exposed
(:mod:`strawpick.runtime.embedding`); each ground-truth box of the tracked class (visible
enough, large enough) is RoI-pooled from that map once as labelled and ``jitters`` more times
with its corners moved by ``jitter`` x its height (Gaussian), the detector's box noise. The
pooled vectors are computed once; training then fits only the projection, with the cosine
softmax classifier of the crop descriptor (:class:`strawpick.models.descriptor.CosineSoftmax`)
over the training identities (an identity is a sequence folder's name and a track id), in
seconds per epoch.

Validation is re-identification across a gap: per validation sequence, the boxes of frames
``1..gallery_frames`` are the gallery and those from frame ``query_from`` on the queries
(CMC rank-1 / rank-5 and mAP, :func:`strawpick.metrics.cmc_map`), the situation
of a berry seen again after the gripper hid it. The best epoch by mAP is kept and exported
with its metadata and verified against torch by :mod:`strawpick.pipelines.embedding_head`, which
composes this training with the export (``strawpick train embedding-head``).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from strawpick.config import save_yaml, to_mapping
from strawpick.datasets.mot import list_sequences, read_frame, read_mot_txt, read_seqinfo
from strawpick.errors import InvalidInputError
from strawpick.metrics import cmc_map
from strawpick.models.checkpoint import EMBEDDING_HEAD, read_checkpoint_of, write_checkpoint
from strawpick.models.descriptor import CosineSoftmax
from strawpick.models.embedding_head import EmbeddingHead
from strawpick.preprocess import boxes_image_to_network
from strawpick.runtime.detector import DetectorConfig, OnnxDetector
from strawpick.runtime.onnx_meta import ModelMeta
from strawpick.train.embedding.config import EmbeddingTrainConfig


@dataclass
class PooledSet:
    """RoI-pooled vectors (M, C pool^2) float16 with their identities, frames and whether each
    row is the labelled box (True) or a jittered copy."""

    pooled: np.ndarray
    ids: np.ndarray
    frames: np.ndarray
    exact: np.ndarray


def pool_sequences(
    root: Path,
    detector: OnnxDetector,
    source_tensor: str,
    head: EmbeddingHead,
    cfg: EmbeddingTrainConfig,
    rng: np.random.Generator,
    jitters: int,
) -> PooledSet:
    """Every usable ground-truth box of every sequence under ``root``, pooled (see module)."""
    from tqdm import tqdm

    pooled, ids, frames, exact = [], [], [], []
    sequences = list_sequences(root)
    for seq in tqdm(sequences, desc=f"pooling {root.name}", disable=not cfg.progress):
        info = read_seqinfo(seq)
        gt = read_mot_txt(seq / "gt" / "gt.txt")
        keep = (gt.conf != 0) & np.isin(gt.classes, cfg.classes)
        keep &= (gt.visibility >= cfg.min_visibility) & (gt.boxes_tlwh[:, 3] >= cfg.min_size)
        gt = gt.select(keep)
        for f in range(1, info.length + 1):
            rows = gt.at_frame(f)
            if not len(rows):
                continue
            image = read_frame(seq, info, f)
            frame = detector.detect_frame(image, [source_tensor])
            boxes = [rows.boxes_xyxy]
            heights = rows.boxes_tlwh[:, 3:4]
            for _ in range(jitters):
                boxes.append(
                    rows.boxes_xyxy + rng.normal(size=(len(rows), 4)) * cfg.jitter * heights
                )
            b = np.concatenate(boxes)
            fmap = torch.from_numpy(np.asarray(frame.maps[source_tensor], np.float32)[None])
            nb = torch.from_numpy(boxes_image_to_network(b, frame.info).astype(np.float32))
            with torch.no_grad():
                pooled.append(head.pooled(fmap, nb).numpy().astype(np.float16))
            ids += [f"{seq.name}/{i}" for i in rows.ids] * (1 + jitters)
            frames += [f] * len(b)
            exact += [True] * len(rows) + [False] * (len(b) - len(rows))
    if not pooled:
        raise InvalidInputError(
            f"{root}: no ground-truth box of classes {cfg.classes} with visibility >= "
            f"{cfg.min_visibility} and height >= {cfg.min_size} px"
        )
    return PooledSet(np.concatenate(pooled), np.array(ids), np.array(frames), np.array(exact))


def evaluate(head: EmbeddingHead, val: PooledSet, cfg: EmbeddingTrainConfig) -> dict[str, float]:
    """Re-ID across the gap (module doc) on the labelled validation boxes."""
    with torch.no_grad():
        feats = head.project(torch.from_numpy(val.pooled.astype(np.float32))).numpy()
    gallery = val.exact & (val.frames <= cfg.gallery_frames)
    query = val.exact & (val.frames >= cfg.query_from)
    return cmc_map(feats[query], val.ids[query], feats[gallery], val.ids[gallery])


@dataclass
class EmbeddingTrainResult:
    """The best epoch's head (eval mode) and the validation scores; ``detector_meta`` and
    ``tensor`` name the detector and its output the head reads, and ``verify_fmap`` /
    ``verify_boxes`` are a real validation frame's map (1, C, H, W) and its labelled boxes in
    network pixels, to verify an export on."""

    head: EmbeddingHead
    best: dict[str, float]
    history: list[dict[str, float]]
    detector_meta: ModelMeta
    tensor: str
    verify_fmap: np.ndarray
    verify_boxes: np.ndarray


def train_embedding_head(cfg: EmbeddingTrainConfig, tensor: str) -> EmbeddingTrainResult:
    """Pool the data from the detector's output ``tensor`` (the source layer's, which the caller
    finds in the detector's graph), fit the projection, keep the best epoch (writes
    ``config.yaml``, ``best.pt`` and the history under ``cfg.out``)."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_yaml(cfg, out / "config.yaml")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    detector = OnnxDetector(cfg.detector, DetectorConfig(), extra_outputs=[tensor])
    blank = np.zeros((detector.meta.input_height, detector.meta.input_width, 3), np.uint8)
    shape = detector.detect_frame(blank, [tensor]).maps[tensor].shape  # (C, H, W)
    stride = detector.meta.input_height // shape[1]
    head = EmbeddingHead(shape[0], stride, cfg.head)
    print(
        f"source: layer {cfg.head.layer} = tensor {tensor!r}, {shape[0]} channels, stride {stride}"
    )
    t0 = time.perf_counter()
    train = pool_sequences(cfg.sequences, detector, tensor, head, cfg, rng, cfg.jitters)
    val = pool_sequences(cfg.val_sequences, detector, tensor, head, cfg, rng, 0)
    names, labels = np.unique(train.ids, return_inverse=True)
    print(
        f"pooled {len(train.ids)} training boxes ({len(names)} identities) and {len(val.ids)} "
        f"validation boxes in {time.perf_counter() - t0:.0f} s"
    )
    queries = int((val.exact & (val.frames >= cfg.query_from)).sum())
    if queries == 0:
        print(
            f"warning: no validation box from frame {cfg.query_from} on (query_from): the "
            "validation sequences are too short, re-ID is not measured (nan) and the last "
            "epoch is kept",
            file=sys.stderr,
        )
    classifier = CosineSoftmax(cfg.head.feature_dim, len(names), kappa_init=cfg.kappa_init)
    params = list(head.parameters()) + list(classifier.parameters())
    optimiser = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    x_all = torch.from_numpy(train.pooled.astype(np.float32))
    y_all = torch.from_numpy(labels.astype(np.int64))
    steps = math.ceil(len(y_all) / cfg.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, cfg.epochs * steps)
    history: list[dict[str, float]] = []
    best: dict[str, float] = {"mAP": -1.0}
    for epoch in range(1, cfg.epochs + 1):
        head.train()
        order = torch.randperm(len(y_all))
        total = 0.0
        for k in range(steps):
            idx = order[k * cfg.batch_size : (k + 1) * cfg.batch_size]
            logits = classifier(head.project(x_all[idx]))
            loss = F.cross_entropy(logits, y_all[idx]) + classifier.penalty()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * len(idx)
        head.eval()
        row = {"epoch": float(epoch), "loss": total / len(y_all), **evaluate(head, val, cfg)}
        history.append(row)
        print(
            f"epoch {epoch:>3}: loss {row['loss']:.3f} rank-1 {row['rank1']:.3f} "
            f"rank-5 {row['rank5']:.3f} mAP {row['mAP']:.3f}"
        )
        # no validation queries (sequences shorter than query_from): the latest epoch is kept
        if math.isnan(row["mAP"]) or row["mAP"] > best["mAP"]:
            best = row
            write_checkpoint(
                out / "best.pt",
                EMBEDDING_HEAD,
                {"config": to_mapping(cfg.head), "state": head.state_dict()},
            )
    _write_history(history, out)
    head.load_state_dict(read_checkpoint_of(out / "best.pt", EMBEDDING_HEAD)["state"])
    fmap, boxes = _verification_input(cfg.val_sequences, detector, tensor, cfg)
    return EmbeddingTrainResult(head, best, history, detector.meta, tensor, fmap, boxes)


def _verification_input(
    root: Path, detector: OnnxDetector, tensor: str, cfg: EmbeddingTrainConfig
) -> tuple[np.ndarray, np.ndarray]:
    """A real validation frame's map and its labelled boxes in network pixels."""
    for seq in list_sequences(root):
        info = read_seqinfo(seq)
        gt = read_mot_txt(seq / "gt" / "gt.txt")
        rows = gt.select((gt.conf != 0) & np.isin(gt.classes, cfg.classes)).at_frame(1)
        if len(rows) >= 2:
            frame = detector.detect_frame(read_frame(seq, info, 1), [tensor])
            return frame.maps[tensor][None], boxes_image_to_network(rows.boxes_xyxy, frame.info)
    raise InvalidInputError(f"{root}: no frame 1 with two boxes to verify the export on")


def _write_history(history: list[dict[str, float]], out: Path) -> None:
    with open(out / "history.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    epochs = [h["epoch"] for h in history]
    for key in ("rank1", "mAP"):
        ax.plot(epochs, [h[key] for h in history], label=key)
    ax.set(xlabel="epoch", ylabel="validation", title="embedding head: re-ID across the gap")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "history.png", dpi=110)
    plt.close(fig)
