"""labelme JSON datasets (the paper's labelling tool): one ``.json`` per image, beside it.

Rectangles and polygons become boxes (a polygon's bounding box; a circle's too); other shape
types (points, lines) carry no box and are reported. ``imagePath`` is relative to the JSON file
and must stay inside the dataset folder: a path outside it is refused. Class names come from a
``labels.txt`` at the root (labelme's ``--labels`` file; ``__ignore__`` and ``_background_`` lines
skipped) when there is one, else from the labels used, sorted. Per-box metadata: booleans go to
the shape's ``flags``, everything else to its ``description`` as a JSON object.
"""

from __future__ import annotations

import json
import os
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from strawpick.datasets.files import list_images, read_text, relative_inside
from strawpick.datasets.types import DetectionSet, Issue, Loaded, Sample

LABELS_FILE = "labels.txt"
LABELME_VERSION = "5.4.1"
_SKIP_LABELS = {"__ignore__", "_background_"}


def _shape_box(shape: dict[str, Any]) -> list[float] | None:
    pts = np.asarray(shape.get("points", []), dtype=np.float64).reshape(-1, 2)
    kind = shape.get("shape_type") or "polygon"
    if kind == "rectangle" and len(pts) == 2 or kind == "polygon" and len(pts) >= 3:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return [lo[0], lo[1], hi[0], hi[1]]
    if kind == "circle" and len(pts) == 2:
        r = float(np.hypot(*(pts[1] - pts[0])))
        return [pts[0][0] - r, pts[0][1] - r, pts[0][0] + r, pts[0][1] + r]
    return None


def _shape_meta(shape: dict[str, Any]) -> dict[str, Any]:
    meta: dict[str, Any] = dict(shape.get("flags") or {})
    text = shape.get("description") or ""
    if text:
        try:
            parsed = json.loads(text)
        except ValueError:
            parsed = None
        meta.update(parsed if isinstance(parsed, dict) else {"description": text})
    return meta


def _read_json(path: Path, rel: str, issues: list[Issue]) -> dict[str, Any] | None:
    try:
        doc = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        msg = f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}"
        issues.append(Issue("error", rel, "", msg, "bad-json"))
        return None
    except ValueError as exc:  # not UTF-8: the message names the byte
        issues.append(Issue("error", rel, "", str(exc).split(": ", 1)[-1], "bad-json"))
        return None
    if not isinstance(doc, dict) or "shapes" not in doc:
        return None  # some other JSON file (a COCO file, a config): not a labelme annotation
    return doc


def _image_of(root: Path, rel: str, doc: dict, issues: list[Issue]) -> str | None:
    image_path = str(doc.get("imagePath") or "").replace("\\", "/")
    if not image_path:
        issues.append(Issue("error", rel, "imagePath", "empty imagePath", "missing-image"))
        return None
    target = (root / rel).parent / image_path
    image = relative_inside(root, target)
    if image is None:
        msg = f"imagePath {image_path!r} points outside the dataset folder (refused)"
        issues.append(Issue("error", rel, "imagePath", msg, "outside-root"))
        return None
    if not target.is_file():
        msg = f"missing image {image} (imagePath {image_path!r})"
        issues.append(Issue("error", rel, "imagePath", msg, "missing-image"))
        return None
    return image


def load(path: Path, *, allow_empty_shapes: bool = False) -> Loaded:
    """Read every labelme JSON under ``path`` (recursive), reporting problems."""
    root = Path(path)
    issues: list[Issue] = []
    labels_file = root / LABELS_FILE
    fixed_names = None
    if labels_file.is_file():
        lines = (s.strip() for s in read_text(labels_file).splitlines())
        fixed_names = tuple(s for s in lines if s and s not in _SKIP_LABELS)
    docs = []
    for json_path in sorted(root.rglob("*.json")):
        rel = json_path.relative_to(root).as_posix()
        if any(p.startswith(".") for p in PurePosixPath(rel).parts):
            continue
        doc = _read_json(json_path, rel, issues)
        if doc is not None:
            docs.append((rel, doc))
    used = sorted({str(s.get("label", "")) for _, d in docs for s in d["shapes"]} - {""})
    names = fixed_names if fixed_names is not None else tuple(used)
    index = {n: i for i, n in enumerate(names)}
    samples, box_where, label_files = [], {}, {}
    for rel, doc in docs:
        image = _image_of(root, rel, doc, issues)
        if image is None:
            continue
        width, height = int(doc.get("imageWidth") or 0), int(doc.get("imageHeight") or 0)
        if width <= 0 or height <= 0:
            msg = f"imageWidth/imageHeight {width}x{height} missing or not positive"
            issues.append(Issue("error", rel, "imageWidth", msg, "bad-size"))
            continue
        boxes, classes, metas, where = [], [], [], []
        if not doc["shapes"]:
            issues.append(Issue("info", rel, "shapes", "no shapes (empty label)", "empty-label"))
        for k, shape in enumerate(doc["shapes"]):
            loc = f"shapes[{k}]"
            label = str(shape.get("label", ""))
            if label not in index:
                msg = f"unknown class {label!r} (known: {', '.join(names)})"
                issues.append(Issue("error", rel, f"{loc}.label", msg, "unknown-class"))
                continue
            try:
                box = _shape_box(shape)
            except (TypeError, ValueError):
                msg = f"points {shape.get('points')!r} are not a list of [x, y]"
                issues.append(Issue("error", rel, f"{loc}.points", msg, "bad-box"))
                continue
            if box is None:  # a berry labelled but not boxed would train as background
                kind, n = shape.get("shape_type"), len(shape.get("points", []))
                msg = f"shape_type {kind!r} with {n} points gives no box"
                if allow_empty_shapes:
                    issues.append(Issue("warning", rel, loc, msg + " (dropped)", "not-a-box"))
                else:
                    msg += " (fix it, or pass --allow-empty-shapes to drop such shapes)"
                    issues.append(Issue("error", rel, loc, msg, "not-a-box"))
                continue
            boxes.append(box)
            classes.append(index[label])
            metas.append(_shape_meta(shape))
            where.append((rel, loc))
        meta = tuple(metas) if any(metas) else ()
        samples.append(Sample(image, width, height, np.array(boxes), np.array(classes), meta))
        box_where[image] = tuple(where)
        label_files[image] = rel
    issues += _shared_stems(root, label_files)
    ds = DetectionSet(root, names, tuple(samples))
    return Loaded(ds, tuple(issues), box_where, label_files, "labelme")


def _shared_stems(root: Path, label_files: dict[str, str]) -> list[Issue]:
    """Images on disk whose labelme file (same stem) holds another image's labels."""
    owner = {json: image for image, json in label_files.items()}
    issues = []
    for image in list_images(root):
        json = json_path(image)
        if image not in label_files and json in owner:
            msg = f"shares its stem with {owner[json]}, whose labels {json} holds: it has none"
            issues.append(Issue("warning", image, "", msg, "shared-label"))
    return issues


def _shape(label: str, box: np.ndarray, meta: dict[str, Any]) -> dict[str, Any]:
    flags = {k: v for k, v in meta.items() if isinstance(v, bool)}
    rest = {k: v for k, v in meta.items() if not isinstance(v, bool)}
    x1, y1, x2, y2 = (float(v) for v in box)
    return {
        "label": label,
        "points": [[x1, y1], [x2, y2]],
        "group_id": None,
        "description": json.dumps(rest) if rest else "",
        "shape_type": "rectangle",
        "flags": flags,
        "mask": None,
    }


def json_path(image: str) -> str:
    """The labelme file of an image: beside it, same stem."""
    return str(PurePosixPath(image).with_suffix(".json"))


def write(ds: DetectionSet, out: Path) -> None:
    """One labelme JSON beside each image under ``out`` (rectangles), and ``labels.txt``."""
    out = Path(out)
    for s in ds.samples:
        shapes = [
            _shape(ds.class_names[int(c)], b, dict(s.meta(i)))
            for i, (b, c) in enumerate(zip(s.boxes_xyxy, s.classes, strict=True))
        ]
        target = out / json_path(s.image)
        doc: dict[str, Any] = {
            "version": LABELME_VERSION,
            "flags": {},
            "shapes": shapes,
            "imagePath": os.path.basename(s.image),
            "imageData": None,
            "imageHeight": s.height,
            "imageWidth": s.width,
        }
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(doc, indent=2))
    (out / LABELS_FILE).write_text("".join(f"{n}\n" for n in ("__ignore__", *ds.class_names)))
