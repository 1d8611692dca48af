"""Identity folders: writer/reader round trip, identity-disjoint splits, query/gallery."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from strawpick.datasets.reid import (
    ReidDataError,
    identity_writer,
    query_gallery_split,
    read_crop,
    read_identity_folders,
    read_reid_splits,
    split_identities,
    write_reid_splits,
)


def write_set(root, n_ids=10, n_crops=6):
    rng = np.random.default_rng(0)
    with identity_writer(root) as w:
        for i in range(n_ids):
            for f in range(n_crops):
                w.add(f"b{i}", f * 3, rng.integers(0, 255, (20, 16, 3), dtype=np.uint8))
    return read_identity_folders(root)


def test_round_trip(tmp_path):
    crop = np.arange(20 * 16 * 3, dtype=np.uint8).reshape(20, 16, 3)
    with identity_writer(tmp_path / "ids") as w:
        path = w.add(7, 12, crop)
    ids = read_identity_folders(tmp_path / "ids")
    assert ids.identities == {"7": ("7/7_000012.png",)}
    assert path.name == "7_000012.png"
    np.testing.assert_array_equal(read_crop(ids.root / "7/7_000012.png"), crop)


def test_failed_write_leaves_no_folder(tmp_path):
    with pytest.raises(RuntimeError), identity_writer(tmp_path / "ids") as w:
        w.add("a", 0, np.zeros((4, 4, 3), np.uint8))
        raise RuntimeError("interrupted")
    assert not (tmp_path / "ids").exists()


def test_split_layout_is_identity_disjoint(tmp_path):
    src = write_set(tmp_path / "ids", n_ids=20)
    splits = write_reid_splits(src, tmp_path / "split", (0.6, 0.2, 0.2), max_queries=2)
    again = read_reid_splits(tmp_path / "split")
    assert set(again) == {"train", "validation", "query", "gallery"}
    train, val = set(splits["train"].identities), set(splits["validation"].identities)
    query, gallery = set(splits["query"].identities), set(splits["gallery"].identities)
    assert len(train) == 12 and len(val) == 4 and query == gallery and len(query) == 4
    assert not (train & val) and not (train & query) and not (val & query)
    for name in query:  # queries are later crops than every gallery crop
        q = splits["query"].identities[name]
        g = splits["gallery"].identities[name]
        assert len(q) == 2 and max(g) < min(q)
    # later crops not picked as queries are left out: they are the queries' next frames
    assert src.num_images - 4 * (6 - 3 - 2) == sum(s.num_images for s in splits.values())


@given(st.integers(3, 60), st.floats(0.05, 0.4), st.floats(0.0, 0.4), st.integers(0, 5))
def test_split_fractions_hold(n, f_val, f_test, seed):
    ids = {f"i{k}": ("a", "b") for k in range(n)}
    f_train = 1 - f_val - f_test
    parts = split_identities(ids, (f_train, f_val, f_test), np.random.default_rng(seed))
    assert sorted(sum(parts.values(), [])) == sorted(ids)
    assert len(parts["validation"]) >= 1 and len(parts["train"]) >= 1
    if n >= 10:
        assert abs(len(parts["validation"]) - f_val * n) <= 1


def test_single_crop_identities_only_train():
    ids = {"a": ("x",), "b": ("x", "y"), "c": ("x", "y")}
    parts = split_identities(ids, (0.4, 0.3, 0.3), np.random.default_rng(0))
    assert "a" in parts["train"]


def test_query_gallery_split_takes_queries_late():
    q, g = query_gallery_split([f"{i:03d}" for i in range(10)], max_queries=3)
    assert g == ["000", "001", "002", "003", "004"] and q == ["005", "007", "009"]
    with pytest.raises(ValueError, match="needs 2 crops"):
        query_gallery_split(["a"])


def test_errors_name_the_folder(tmp_path):
    with pytest.raises(ReidDataError, match="no such folder"):
        read_identity_folders(tmp_path / "missing")
    (tmp_path / "empty" / "x").mkdir(parents=True)
    with pytest.raises(ReidDataError, match="empty: no identity folder"):
        read_identity_folders(tmp_path / "empty")
    with (
        pytest.raises(ValueError, match="cannot be a folder name"),
        identity_writer(tmp_path / "w") as w,
    ):
        w.add("../x", 0, np.zeros((2, 2, 3), np.uint8))
