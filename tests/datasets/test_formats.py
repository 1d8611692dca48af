"""Readers and writers: round trips between every pair of formats, layouts, safety of writes."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.datasets import (
    FORMATS,
    DatasetError,
    DetectionSet,
    Sample,
    read_dataset,
    write_dataset,
)
from strawpick.datasets.formats import convert, detect_format

# YOLO stores normalised coordinates with 6 decimals: at most 0.5e-6 * 96 px of error
TOL_PX = 1e-3


def _tree_hashes(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def assert_same_boxes(a: DetectionSet, b: DetectionSet) -> None:
    assert a.class_names == b.class_names
    assert [s.image for s in a.samples] == [s.image for s in b.samples]
    for sa, sb in zip(a.samples, b.samples, strict=True):
        assert (sa.width, sa.height) == (sb.width, sb.height)
        np.testing.assert_allclose(sa.boxes_xyxy, sb.boxes_xyxy, atol=TOL_PX)
        np.testing.assert_array_equal(sa.classes, sb.classes)
        assert [dict(m) for m in sa.box_meta] == [dict(m) for m in sb.box_meta]


@pytest.mark.parametrize("src", FORMATS)
@pytest.mark.parametrize("dst", FORMATS)
def test_round_trip_a_b_a(make_set, tmp_path, src, dst):
    original = make_set(src, n=3)
    src_hashes = _tree_hashes(original.root)
    first = read_dataset(original.root, src)
    assert_same_boxes(original, first)
    convert(original.root, tmp_path / "b", src, dst)
    convert(tmp_path / "b", tmp_path / "a2", dst, src)
    back = read_dataset(tmp_path / "a2", src)
    assert_same_boxes(original, back)
    assert {s.image for s in back.samples} == {s.image for s in original.samples}
    assert _tree_hashes(original.root) == src_hashes  # the source is never touched


@pytest.mark.parametrize("fmt", FORMATS)
def test_splits_survive_conversion(make_set, tmp_path, fmt):
    ds = make_set("yolo", n=4)
    images = [s.image for s in ds.samples]
    with_split = DetectionSet(
        ds.root, ds.class_names, ds.samples, {"train": tuple(images[:3]), "valid": (images[3],)}
    )
    write_dataset(with_split, tmp_path / "out", fmt)
    back = read_dataset(tmp_path / "out", fmt)
    assert back.splits == {"train": tuple(images[:3]), "valid": (images[3],)}
    assert detect_format(tmp_path / "out") == fmt


def test_yolo_layout_is_darknets(make_set):
    ds = make_set("yolo", n=2)
    root = ds.root
    assert (root / "images/img_00.txt").is_file()  # darknet: the .txt beside the image
    assert (root / "obj.names").read_text().split() == ["ripe", "unripe"]
    data = (root / "obj.data").read_text()
    assert "classes = 2" in data and "train = train.txt" in data and "names = obj.names" in data
    assert (root / "train.txt").read_text().split() == [s.image for s in ds.samples]
    cls, cx, cy, w, h = (root / "images/img_00.txt").read_text().split()
    assert int(cls) == 0 and float(cx) == pytest.approx((4 + 40) / 2 / 96, abs=1e-6)
    assert float(h) == pytest.approx((30.5 - 6) / 64, abs=1e-6)


def test_yolo_reads_images_labels_layout(tmp_path, make_set):
    ds = make_set("yolo", n=2)
    for s in ds.samples:  # move labels to labels/ as other YOLO tools lay them out
        txt = ds.root / Path(s.image).with_suffix(".txt")
        target = ds.root / "labels" / txt.name
        target.parent.mkdir(exist_ok=True)
        txt.rename(target)
    assert_same_boxes(ds, read_dataset(ds.root, "yolo"))


@pytest.mark.parametrize("fmt", ["yolo", "labelme"])
def test_write_in_place_beside_existing_images(make_set, fmt):
    """The simulator saves images first, then calls write_dataset(ds, ds.root, fmt)."""
    ds = make_set(fmt, n=3)  # make_set writes in place
    images = sorted(p.relative_to(ds.root).as_posix() for p in ds.root.rglob("*.png"))
    assert images == sorted(s.image for s in ds.samples)  # nothing copied or moved
    assert_same_boxes(ds, read_dataset(ds.root, fmt))


def test_labelme_polygon_and_rectangle_any_direction(tmp_path):
    root = tmp_path / "lm"
    root.mkdir()
    import cv2

    cv2.imwrite(str(root / "a.jpg"), np.zeros((50, 60, 3), np.uint8))
    doc = {
        "version": "5.4.1",
        "flags": {},
        "imagePath": "a.jpg",
        "imageData": None,
        "imageWidth": 60,
        "imageHeight": 50,
        "shapes": [
            {"label": "ripe", "points": [[30, 40], [10, 5]], "shape_type": "rectangle"},
            {
                "label": "unripe",
                "points": [[20, 10], [40, 12], [35, 30], [22, 25]],
                "shape_type": "polygon",
                "flags": {"visible": True},
                "description": '{"occlusion": 0.5}',
            },
        ],
    }
    (root / "a.json").write_text(json.dumps(doc))
    ds = read_dataset(root, "labelme")
    assert ds.class_names == ("ripe", "unripe")
    np.testing.assert_allclose(ds.samples[0].boxes_xyxy, [[10, 5, 30, 40], [20, 10, 40, 30]])
    assert dict(ds.samples[0].box_meta[1]) == {"visible": True, "occlusion": 0.5}


def test_coco_category_ids_need_not_be_contiguous(tmp_path):
    import cv2

    root = tmp_path / "coco"
    root.mkdir()
    cv2.imwrite(str(root / "x.png"), np.zeros((40, 40, 3), np.uint8))
    doc = {
        "images": [{"id": 7, "file_name": "x.png", "width": 40, "height": 40}],
        "annotations": [
            {"id": 1, "image_id": 7, "category_id": 12, "bbox": [1, 2, 10, 20]},
            {"id": 2, "image_id": 7, "category_id": 3, "bbox": [5, 5, 5, 5]},
        ],
        "categories": [{"id": 12, "name": "unripe"}, {"id": 3, "name": "ripe"}],
    }
    (root / "annotations.json").write_text(json.dumps(doc))
    ds = read_dataset(root / "annotations.json")
    assert ds.class_names == ("ripe", "unripe")
    np.testing.assert_array_equal(ds.samples[0].classes, [1, 0])
    np.testing.assert_allclose(ds.samples[0].boxes_xyxy, [[1, 2, 11, 22], [5, 5, 10, 10]])


def test_refuses_non_empty_destination(make_set, tmp_path):
    ds = make_set("yolo", n=1)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "keep.txt").write_text("user data")
    with pytest.raises(FileExistsError, match="not empty"):
        write_dataset(ds, tmp_path / "busy", "coco")
    assert (tmp_path / "busy" / "keep.txt").read_text() == "user data"


def test_failed_write_leaves_no_output(make_set, tmp_path):
    ds = make_set("yolo", n=2)
    (ds.root / ds.samples[1].image).unlink()  # the copy of the second image fails
    with pytest.raises(FileNotFoundError):
        write_dataset(ds, tmp_path / "out", "labelme")
    assert not (tmp_path / "out").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


def test_read_refuses_a_dataset_with_errors(make_set):
    ds = make_set("yolo", n=2)
    label = ds.root / "images/img_00.txt"
    label.write_text(label.read_text() + "5 0.5 0.5 0.1 0.1\n")
    with pytest.raises(DatasetError, match=r"images/img_00.txt:line 2: unknown class 5"):
        read_dataset(ds.root, "yolo")


def test_yolo_lists_with_darknet_style_and_outside_paths(tmp_path, make_set):
    ds = make_set("yolo", n=3, name="data")  # the dataset at <tmp>/data, darknet runs in <tmp>
    images = [s.image for s in ds.samples]
    (ds.root / "train.txt").write_text(f"data/{images[0]}\n{ds.root / images[1]}\n{images[2]}\n")
    assert [s.image for s in read_dataset(ds.root, "yolo").samples] == images
    (tmp_path / "other.png").write_bytes((ds.root / images[0]).read_bytes())
    (ds.root / "train.txt").write_text(f"{images[0]}\n{tmp_path / 'other.png'}\n../other.png\n")
    with pytest.raises(DatasetError) as err:
        read_dataset(ds.root, "yolo")
    refused = [i for i in err.value.issues if i.code == "outside-root"]
    assert [(i.file, i.where) for i in refused] == [
        ("train.txt", "line 2"),
        ("train.txt", "line 3"),
    ]


@settings(max_examples=15, deadline=None)
@given(
    width=st.integers(8, 300),
    height=st.integers(8, 300),
    unit_boxes=st.lists(
        st.tuples(*[st.floats(0.0, 1.0)] * 4, st.integers(0, 2)), min_size=0, max_size=6
    ),
    fmt=st.sampled_from(FORMATS),
)
def test_any_boxes_round_trip(tmp_path_factory, width, height, unit_boxes, fmt):
    import cv2

    root = tmp_path_factory.mktemp("prop")
    cv2.imwrite(str(root / "im.png"), np.zeros((height, width, 3), np.uint8))
    boxes, classes = [], []
    for a, b, c, d, cls in unit_boxes:
        x1, x2 = sorted((a * width, c * width))
        y1, y2 = sorted((b * height, d * height))
        if x2 - x1 > 0.01 and y2 - y1 > 0.01:
            boxes.append([x1, y1, x2, y2])
            classes.append(cls)
    sample = Sample("im.png", width, height, np.array(boxes), np.array(classes))
    ds = DetectionSet(root, ("a", "b", "c"), (sample,))
    write_dataset(ds, root, fmt)
    assert_same_boxes(ds, read_dataset(root, fmt))


def test_exif_rotated_jpeg_has_the_size_decoders_see(tmp_path):
    from PIL import Image

    from strawpick.datasets.check import check_dataset
    from strawpick.datasets.files import image_size

    root = tmp_path / "exif"
    root.mkdir()
    exif = Image.Exif()
    exif[0x0112] = 6  # stored 60x40, shown rotated a quarter turn: 40x60
    Image.new("RGB", (60, 40), (200, 30, 30)).save(root / "r.jpg", exif=exif)
    assert image_size(root / "r.jpg") == (40, 60)
    (root / "obj.names").write_text("ripe\n")
    (root / "r.txt").write_text("0 0.5 0.5 0.5 0.5\n")
    ds = read_dataset(root, "yolo")
    assert (ds.samples[0].width, ds.samples[0].height) == (40, 60)
    assert check_dataset(root).ok
