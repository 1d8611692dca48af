"""Tracking evaluation: MOTA, IDF1, ID switches and fragmentations through motmetrics.

Ground truth and hypotheses are per-frame ``(ids (M,), boxes (M, 4) xyxy pixels)``. The
frame-to-frame distances are computed here (``1 - IoU``, no pairing below ``iou_threshold``)
with :func:`strawpick.geometry.iou_matrix_xyxy`: motmetrics 1.4's own ``iou_matrix`` calls
``np.asfarray``, which NumPy 2 removed, so it is never called and NumPy is never patched.

:func:`run_tracker` runs a :class:`~strawpick.runtime.tracking.Tracker` over per-frame
detections and features and returns its hypotheses in the same form;
:func:`evaluate_mot_sequences` does it all for folders of MOTChallenge sequences.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import motmetrics as mm
import numpy as np

from strawpick.config import check_range, save_yaml, spec, to_mapping
from strawpick.datasets.mot import (
    MotRows,
    SeqInfo,
    list_sequences,
    read_frame,
    read_mot_txt,
    read_seqinfo,
    write_mot_txt,
)
from strawpick.geometry import iou_matrix_xyxy, xyxy_to_tlwh
from strawpick.runtime.tracking.tracker import Tracker, TrackerConfig
from strawpick.types import Detections

#: motmetrics metric names -> the names in strawpick's summaries.
METRICS: dict[str, str] = {
    "mota": "MOTA",
    "motp": "MOTP",
    "idf1": "IDF1",
    "idp": "IDP",
    "idr": "IDR",
    "num_switches": "ID_switches",
    "num_fragmentations": "fragmentations",
    "precision": "precision",
    "recall": "recall",
    "num_false_positives": "false_positives",
    "num_misses": "misses",
    "num_objects": "gt_boxes",
    "num_unique_objects": "gt_ids",
    "mostly_tracked": "mostly_tracked",
    "mostly_lost": "mostly_lost",
}


@dataclass(frozen=True)
class FrameBoxes:
    """The boxes of one frame: frame number (1-based), ids (M,), boxes_xyxy (M, 4) pixels."""

    frame: int
    ids: np.ndarray
    boxes_xyxy: np.ndarray


def iou_distances(gt_xyxy: np.ndarray, hyp_xyxy: np.ndarray, iou_threshold: float) -> np.ndarray:
    """(M, K) motmetrics distances: ``1 - IoU``, NaN (no pairing) where IoU < iou_threshold."""
    iou = iou_matrix_xyxy(gt_xyxy, hyp_xyxy)
    return np.where(iou >= iou_threshold, 1.0 - iou, np.nan)


def accumulate(
    gt: Sequence[FrameBoxes], hyp: Sequence[FrameBoxes], iou_threshold: float = 0.5
) -> mm.MOTAccumulator:
    """Match ground truth and hypotheses frame by frame; frames missing on one side count as
    empty there."""
    acc = mm.MOTAccumulator(auto_id=False)
    gt_by_frame = {f.frame: f for f in gt}
    hyp_by_frame = {f.frame: f for f in hyp}
    empty = FrameBoxes(0, np.zeros(0, np.int64), np.zeros((0, 4)))
    for frame in sorted(set(gt_by_frame) | set(hyp_by_frame)):
        g = gt_by_frame.get(frame, empty)
        h = hyp_by_frame.get(frame, empty)
        acc.update(
            g.ids.tolist(),
            h.ids.tolist(),
            iou_distances(g.boxes_xyxy, h.boxes_xyxy, iou_threshold),
            frameid=frame,
        )
    return acc


def summarize(accumulators: Mapping[str, mm.MOTAccumulator]) -> dict[str, dict[str, float]]:
    """Per sequence and ``OVERALL``: every metric of :data:`METRICS`, as plain floats."""
    names = list(accumulators)
    mh = mm.metrics.create()
    table = mh.compute_many(
        [accumulators[n] for n in names],
        metrics=list(METRICS),
        names=names,
        generate_overall=len(names) > 1,
    )
    out: dict[str, dict[str, float]] = {}
    for row_name, row in table.iterrows():
        out[str(row_name)] = {METRICS[m]: float(row[m]) for m in METRICS}
    if len(names) == 1:
        out["OVERALL"] = dict(out[names[0]])
    return out


def run_tracker(
    frames: Iterable[tuple[Detections, np.ndarray | None]],
    config: TrackerConfig | None = None,
    max_time_since_update: int | None = None,
) -> list[FrameBoxes]:
    """Track a sequence of ``(detections, features (N, D) or None)`` frames -> hypotheses
    (features None throughout needs ``config.appearance`` False).

    A track is reported as ``config.output`` says (default: in the frames it was matched), or
    up to ``max_time_since_update`` frames after its last match (at its predicted box).
    """
    tracker = Tracker(config)
    hyp = []
    for i, (detections, features) in enumerate(frames, start=1):
        tracker.step(detections, features)
        outputs = tracker.outputs(max_time_since_update)
        ids = np.array([o.track_id for o in outputs], dtype=np.int64)
        boxes = np.array([o.box_xyxy for o in outputs], dtype=np.float64).reshape(-1, 4)
        hyp.append(FrameBoxes(i, ids, boxes))
    return hyp


# --- MOTChallenge sequences -----------------------------------------------------------------


#: where the tracker's detections come from (see :class:`TrackingEvalConfig`)
DetectionSource = Literal["gt-noisy", "det"]


@dataclass(frozen=True)
class TrackingEvalConfig:
    """``strawpick eval tracker``: which detections feed the tracker and what counts as truth.

    detections: ``det`` reads det/det.txt (boxes without a class, as in MOTChallenge's own
    files, are taken as class ``det_class``);
    ``gt-noisy`` makes detections from gt.txt with ``box_noise`` x height pixel jitter, a
    ``p_miss`` chance per box of a missed detection and scores of 1. descriptor: the appearance
    model (a crop descriptor, or an embedding head, which also needs its ``detector``; the
    detector then runs on every frame for its feature map, while the boxes stay those above).
    classes: MOT class numbers evaluated (strawpick's: 1 ripe, 2 unripe; MOTChallenge: 1
    pedestrian).
    """

    sequences: Path
    out: Path = spec(Path("runs/eval_tracker"), help="output folder")
    detections: DetectionSource = spec(
        "gt-noisy",
        help="tracker input: jittered ground truth with misses (gt-noisy) or det/det.txt",
    )
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    descriptor: Path | None = spec(
        None, help="appearance model ONNX: a crop descriptor or an embedding head (None: none)"
    )
    detector: Path | None = spec(
        None, help="the detector ONNX an embedding head reads its map from"
    )
    classes: tuple[int, ...] = spec((1,), lo=0, help="MOT class numbers scored")
    min_visibility: float = spec(0.0, lo=0.0, hi=1.0, help="ground truth below is not scored")
    iou_threshold: float = spec(0.5, lo=0.01, hi=1.0)
    box_noise: float = spec(0.03, lo=0.0, hi=1.0)
    p_miss: float = spec(0.05, lo=0.0, hi=1.0)
    det_class: int = spec(0, lo=0, help="strawpick class index given to det.txt boxes")
    seed: int = spec(0, help="noise of gt-noisy detections")
    plots: bool = spec(True, help="PNG plots")

    def __post_init__(self) -> None:
        check_range(self)
        if self.detections not in ("gt-noisy", "det"):
            raise ValueError(f"detections: expected 'gt-noisy' or 'det', got {self.detections!r}")


def truth_frames(
    gt: MotRows, length: int, classes: Sequence[int], min_vis: float
) -> list[FrameBoxes]:
    """The ground truth that counts: considered rows of ``classes`` at ``min_vis`` or more."""
    keep = gt.select((gt.conf != 0) & np.isin(gt.classes, classes) & (gt.visibility >= min_vis))
    return [
        FrameBoxes(f, keep.at_frame(f).ids, keep.at_frame(f).boxes_xyxy)
        for f in range(1, length + 1)
    ]


def sequence_detections(
    seq_dir: Path, info: SeqInfo, cfg: TrackingEvalConfig, rng: np.random.Generator
) -> list[Detections]:
    """Per frame, the detections the tracker gets (see :class:`TrackingEvalConfig`)."""
    out = []
    if cfg.detections == "det":
        det = read_mot_txt(seq_dir / "det" / "det.txt")
        for f in range(1, info.length + 1):
            rows = det.at_frame(f)
            # strawpick's det.txt carries class + 1 in column 8; MOTChallenge's has -1 there
            cls = np.where(rows.classes > 0, rows.classes - 1, cfg.det_class).astype(np.int64)
            out.append(
                Detections(rows.boxes_xyxy.astype(np.float32), rows.conf.astype(np.float32), cls)
            )
        return out
    gt = read_mot_txt(seq_dir / "gt" / "gt.txt")
    gt = gt.select((gt.conf != 0) & (gt.classes >= 1))
    for f in range(1, info.length + 1):
        rows = gt.at_frame(f)
        rows = rows.select(rng.random(len(rows)) >= cfg.p_miss)
        boxes = rows.boxes_xyxy
        boxes = boxes + rng.normal(size=boxes.shape) * cfg.box_noise * rows.boxes_tlwh[:, 3:4]
        out.append(
            Detections(
                boxes.astype(np.float32),
                np.ones(len(rows), np.float32),
                (rows.classes - 1).astype(np.int64),
            )
        )
    return out


def appearance(descriptor: Path | None, detector: Path | None) -> Any:
    """The FeatureExtractor of ``descriptor`` (None: no appearance). An embedding head needs
    its detector's file; a crop descriptor ignores ``detector``."""
    if descriptor is None:
        return None
    from strawpick.runtime.detector import OnnxDetector
    from strawpick.runtime.embedding import appearance_model
    from strawpick.runtime.onnx_meta import read_meta

    if read_meta(descriptor).kind == "embedding_head" and detector is None:
        raise ValueError(f"{descriptor}: an embedding head; name its detector (--detector)")
    return appearance_model(descriptor, OnnxDetector(detector) if detector else None)


def sequence_features(
    seq_dir: Path, info: SeqInfo, detections: Sequence[Detections], model: Any
) -> list[np.ndarray | None]:
    """Per frame (N, D) appearance features of ``model`` (:func:`appearance`) on the frame's
    boxes, or, with no model, None (the tracker's motion-only cascade)."""
    if model is None:
        return [None] * len(detections)
    return [
        model.features(read_frame(seq_dir, info, f), d.boxes_xyxy)
        for f, d in enumerate(detections, start=1)
    ]


def evaluate_mot_sequences(cfg: TrackingEvalConfig) -> dict[str, Any]:
    """Track every sequence under ``cfg.sequences`` and score it; writes under ``cfg.out``:
    ``summary.json`` (per sequence and OVERALL), ``<seq>.txt`` (tracks, MOTChallenge result
    format), ``config.yaml`` and, with ``plots``, ``metrics.png`` and ``<seq>_tracks.png``."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_yaml(cfg, out / "config.yaml")
    accs: dict[str, mm.MOTAccumulator] = {}
    tracks: dict[str, list[FrameBoxes]] = {}
    rng = np.random.default_rng(cfg.seed)
    model = appearance(cfg.descriptor, cfg.detector)
    if model is not None and not cfg.tracker.appearance:
        raise ValueError("tracker appearance is False but a descriptor was given: leave one out")
    # the tracker tracks on appearance exactly when there is an appearance model
    tracker = replace(cfg.tracker, appearance=model is not None)
    for seq_dir in list_sequences(cfg.sequences):
        info = read_seqinfo(seq_dir)
        detections = sequence_detections(seq_dir, info, cfg, rng)
        features = sequence_features(seq_dir, info, detections, model)
        hyp = run_tracker(zip(detections, features, strict=True), tracker)
        truth = truth_frames(
            read_mot_txt(seq_dir / "gt" / "gt.txt"), info.length, cfg.classes, cfg.min_visibility
        )
        accs[info.name] = accumulate(truth, hyp, cfg.iou_threshold)
        tracks[info.name] = hyp
        write_mot_txt(out / f"{info.name}.txt", _hyp_rows(hyp), "res")
    summary = summarize(accs)
    result = {"config": to_mapping(cfg), "sequences": summary}
    (out / "summary.json").write_text(json.dumps(result, indent=2))
    if cfg.plots:
        plot_summary(summary, out / "metrics.png")
        for name, hyp in tracks.items():
            plot_tracks(hyp, out / f"{name}_tracks.png", name)
    return result


def _hyp_rows(hyp: Sequence[FrameBoxes]) -> MotRows:
    frames = np.concatenate([np.full(len(h.ids), h.frame) for h in hyp] or [np.zeros(0)])
    ids = np.concatenate([h.ids for h in hyp] or [np.zeros(0)])
    boxes = np.concatenate([h.boxes_xyxy for h in hyp] or [np.zeros((0, 4))])
    n = len(frames)
    return MotRows(
        frames.astype(np.int64),
        ids.astype(np.int64),
        xyxy_to_tlwh(boxes.reshape(-1, 4)),
        np.ones(n),
        np.full(n, -1, np.int64),
        np.full(n, -1.0),
    )


def plot_summary(summary: Mapping[str, Mapping[str, float]], path: Path) -> Path:
    """Bars of MOTA and IDF1, and ID switches, per sequence (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in summary if n != "OVERALL"] + ["OVERALL"]
    x = np.arange(len(names))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(max(6, 1.2 * len(names) + 3), 3.5))
    ax1.bar(x - 0.2, [summary[n]["MOTA"] for n in names], 0.4, label="MOTA")
    ax1.bar(x + 0.2, [summary[n]["IDF1"] for n in names], 0.4, label="IDF1")
    ax1.set_ylim(min(0.0, *[summary[n]["MOTA"] for n in names]), 1.0)
    ax1.legend(loc="lower right")
    ax2.bar(x, [summary[n]["ID_switches"] for n in names], color="tab:red")
    ax2.set_title("ID switches")
    for ax in (ax1, ax2):
        ax.set_xticks(x, names, rotation=30, ha="right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_tracks(hyp: Sequence[FrameBoxes], path: Path, title: str) -> Path:
    """Each track id's frames as a horizontal line (gaps are frames it was not reported)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for h in hyp:
        ax.scatter(
            np.full(len(h.ids), h.frame), h.ids, s=2, c=h.ids % 10, cmap="tab10", vmin=0, vmax=9
        )
    ax.set_xlabel("frame")
    ax.set_ylabel("track id")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
