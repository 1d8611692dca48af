"""The training dataset: tensors and targets, determinism, collate, plain / letterbox path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from strawpick.datasets.augment import AugmentConfig
from strawpick.datasets.torch_dataset import DetectionTorchDataset, collate_fn


@pytest.fixture
def ds(make_set):
    return make_set("yolo", n=4)


def test_items_are_tensors_and_normalised_targets(ds):
    data = DetectionTorchDataset(ds, 64, 48, AugmentConfig(), seed=3)
    for i in range(len(data)):
        image, targets = data[i]
        assert image.shape == (3, 48, 64) and image.dtype == torch.float32
        assert float(image.min()) >= 0.0 and float(image.max()) <= 1.0
        assert targets.dtype == torch.float32 and targets.shape[1] == 5
        assert torch.all((targets[:, 1:] >= 0) & (targets[:, 1:] <= 1))
        assert set(targets[:, 0].tolist()) <= {0.0, 1.0}


def test_same_seed_epoch_index_same_item(ds):
    a = DetectionTorchDataset(ds, 64, 64, AugmentConfig(), seed=7)
    b = DetectionTorchDataset(ds, 64, 64, AugmentConfig(), seed=7)
    b.set_epoch(2)
    for i in range(len(a)):
        xa, ta = a[(i, 2)]
        xb, tb = b[i]
        assert torch.equal(xa, xb) and torch.equal(ta, tb)
    other = [not torch.equal(a[(i, 2)][0], a[(i, 3)][0]) for i in range(len(a))]
    assert any(other)  # another epoch draws other augmentations
    assert not torch.equal(
        a[(0, 2)][0], DetectionTorchDataset(ds, 64, 64, AugmentConfig(), 8)[(0, 2)][0]
    )


def test_loader_workers_do_not_change_the_items(ds):
    data = DetectionTorchDataset(ds, 64, 64, AugmentConfig(), seed=1)
    data.set_epoch(4)

    def batches(workers):
        loader = torch.utils.data.DataLoader(
            data, batch_size=2, num_workers=workers, collate_fn=collate_fn
        )
        return list(loader)

    for (xa, ta), (xb, tb) in zip(batches(0), batches(2), strict=True):
        assert torch.equal(xa, xb) and torch.equal(ta, tb)


def test_network_size_in_the_index(ds):
    data = DetectionTorchDataset(ds, 64, 64, AugmentConfig(), seed=1)
    image, _ = data[(1, 0, 96, 32)]
    assert image.shape == (3, 32, 96)


def test_collate(ds):
    data = DetectionTorchDataset(ds, 64, 64, None)
    images, targets = collate_fn([data[0], data[1], data[2]])
    assert images.shape == (3, 3, 64, 64)
    n = [len(s.classes) for s in ds.samples[:3]]
    assert targets.shape == (sum(n), 6)
    assert targets[:, 0].tolist() == [0.0] * n[0] + [1.0] * n[1] + [2.0] * n[2]


@pytest.mark.parametrize("letter_box", [False, True])
def test_plain_path_matches_the_labels(ds, letter_box):
    data = DetectionTorchDataset(ds, 64, 64, None, letter_box=letter_box)
    s = ds.samples[0]  # 96x64 image
    _, targets = data[0]
    x1, y1, x2, y2 = s.boxes_xyxy[0]
    if letter_box:  # resized to 64x42 (integer height), placed from row 11
        sx, sy, dy = 64 / 96, 42 / 64, (64 - 42) // 2
        expect = [(x1 + x2) / 2 * sx / 64, ((y1 + y2) / 2 * sy + dy) / 64]
    else:
        expect = [(x1 + x2) / 2 / 96, (y1 + y2) / 2 / 64]
    np.testing.assert_allclose(targets[0, 1:3].numpy(), expect, atol=1e-5)
    image, _ = data[0]
    if letter_box:
        assert torch.allclose(image[:, 0, :], torch.tensor(0.5))  # darknet's grey fill


def test_size_mismatch_and_unreadable_are_errors(ds):
    (ds.root / ds.samples[1].image).write_bytes(b"broken")
    data = DetectionTorchDataset(ds, 64, 64, AugmentConfig(mosaic=False))
    with pytest.raises(OSError, match="img_01.png: missing or unreadable image"):
        data[1]
    with pytest.raises(IndexError):
        data[9]
