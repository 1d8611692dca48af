"""``strawpick data stats``: boxes and images per class, and box-size histograms as a PNG."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strawpick.datasets.types import DetectionSet


@dataclass(frozen=True)
class ClassStats:
    """Per class: boxes, images with at least one box, box widths and heights (pixels)."""

    name: str
    boxes: int
    images: int
    widths: np.ndarray
    heights: np.ndarray


def class_stats(ds: DetectionSet) -> list[ClassStats]:
    """One entry per class of ``ds``, in class order."""
    out = []
    for k, name in enumerate(ds.class_names):
        widths, heights, images = [], [], 0
        for s in ds.samples:
            m = s.classes == k
            if m.any():
                images += 1
                widths.append(s.boxes_xyxy[m, 2] - s.boxes_xyxy[m, 0])
                heights.append(s.boxes_xyxy[m, 3] - s.boxes_xyxy[m, 1])
        w = np.concatenate(widths) if widths else np.zeros(0)
        h = np.concatenate(heights) if heights else np.zeros(0)
        out.append(ClassStats(name, len(w), images, w, h))
    return out


def format_stats(ds: DetectionSet, stats: list[ClassStats]) -> str:
    """A text table: class, boxes, images, median box width x height."""
    empty = sum(1 for s in ds.samples if len(s.classes) == 0)
    lines = [
        f"{ds.root}: {len(ds.samples)} images ({empty} without boxes), "
        f"{sum(c.boxes for c in stats)} boxes",
        f"{'class':<16} {'boxes':>7} {'images':>7} {'median w x h (px)':>20}",
    ]
    for c in stats:
        size = f"{np.median(c.widths):.1f} x {np.median(c.heights):.1f}" if c.boxes else "-"
        lines.append(f"{c.name:<16} {c.boxes:>7} {c.images:>7} {size:>20}")
    return "\n".join(lines)


def plot_stats(ds: DetectionSet, stats: list[ClassStats], out: Path, bins: int = 30) -> Path:
    """Counts per class and histograms of box width, height and sqrt(area) per class, as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    colours = [f"C{k}" for k in range(len(stats))]
    axes[0].bar([c.name for c in stats], [c.boxes for c in stats], color=colours)
    axes[0].set_title("boxes per class")
    panels = (
        ("box width (px)", lambda c: c.widths),
        ("box height (px)", lambda c: c.heights),
        ("sqrt(box area) (px)", lambda c: np.sqrt(c.widths * c.heights)),
    )
    for ax, (title, values) in zip(axes[1:], panels, strict=True):
        every = np.concatenate([values(c) for c in stats]) if stats else np.zeros(0)
        edges = np.histogram_bin_edges(every, bins=bins) if len(every) else bins
        for c, colour in zip(stats, colours, strict=True):
            if c.boxes:
                ax.hist(values(c), bins=edges, alpha=0.6, label=c.name, color=colour)
        ax.set_title(title)
        ax.legend(fontsize="small")
    fig.suptitle(f"{ds.root.name}: {len(ds.samples)} images")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
