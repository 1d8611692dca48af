"""Detection: threshold, per-class greedy and DIoU NMS, boxes in the original image."""

import numpy as np
import pytest
import torch

from strawpick.models.cfg import parse_cfg
from strawpick.models.darknet import Darknet
from strawpick.models.inference import DetectOptions, detect
from strawpick.models.nms import diou_matrix, nms_per_class

# One 1x1 convolution with stride 32 on a 64x64 input: a 2x2 grid, one anchor, two classes.
CFG = (
    "[net]\nwidth=64\nheight=64\nchannels=3\n"
    "[convolutional]\nfilters=7\nsize=1\nstride=32\nactivation=linear\n"
    "[yolo]\nmask=0\nanchors=20,20\nclasses=2\nnum=1\nnms_kind=NMS\n"
)


def _model(nms_kind: str = "greedynms") -> Darknet:
    model = Darknet(parse_cfg(CFG.replace("NMS", nms_kind)))
    conv = model.layers[0].conv
    with torch.no_grad():
        conv.weight.zero_()
        # x, y at the cell centre, w, h = the anchor, objectness and class 0 sure, class 1 not
        conv.bias.copy_(torch.tensor([0.0, 0.0, 0.0, 0.0, 10.0, 10.0, -10.0]))
    return model


def test_every_cell_detects_class_zero_in_original_pixels():
    image = np.zeros((64, 128, 3), np.uint8)  # twice as wide as the network input
    found = detect(_model(), [image])[0]
    assert len(found) == 4 and set(found.classes.tolist()) == {0}
    assert np.all(found.scores > 0.99)
    order = np.lexsort((found.boxes_xyxy[:, 0], found.boxes_xyxy[:, 1]))
    np.testing.assert_allclose(
        found.boxes_xyxy[order],
        [[12, 6, 52, 26], [76, 6, 116, 26], [12, 38, 52, 58], [76, 38, 116, 58]],
        atol=1e-4,
    )


def test_letterbox_maps_back_through_the_offset():
    image = np.zeros((64, 128, 3), np.uint8)  # letterboxed to 64x32 at dy = 16
    found = detect(_model(), [image], DetectOptions(letterbox=True))[0]
    top = found.boxes_xyxy[np.argmin(found.boxes_xyxy[:, 1] + found.boxes_xyxy[:, 0])]
    # cell (0, 0): centre (16, 16) on the network = (32, 0) in the image; size 20 -> 40
    np.testing.assert_allclose(top, [12, 0, 52, 20], atol=1e-4)  # y clipped at 0


def test_confidence_threshold():
    model = _model()
    with torch.no_grad():
        model.layers[0].conv.bias[4] = 0.0  # objectness 0.5: score 0.5 < 0.7
    assert len(detect(model, [np.zeros((64, 64, 3), np.uint8)])[0]) == 0
    assert len(detect(model, [np.zeros((64, 64, 3), np.uint8)], DetectOptions(conf=0.4))[0]) == 4


def test_diou_matrix_formula():
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0]], dtype=torch.float64)
    iou = 50.0 / 150.0
    d2, c2 = 25.0, 15.0**2 + 10.0**2
    expected = iou - (d2 / c2) ** 0.6
    assert diou_matrix(boxes)[0, 1].item() == pytest.approx(expected)
    assert diou_matrix(boxes)[0, 0].item() == pytest.approx(1.0)


def test_diou_keeps_what_greedy_suppresses():
    boxes = torch.tensor([[0.0, 0.0, 10.0, 10.0], [2.0, 0.0, 12.0, 10.0]])  # IoU 0.667
    scores = torch.tensor([0.9, 0.8])
    classes = torch.tensor([0, 0])
    assert nms_per_class(boxes, scores, classes, 0.6, "greedynms").tolist() == [0]
    # DIoU: 0.667 - (4 / 244) ** 0.6 = 0.58 <= 0.6: both stay
    assert nms_per_class(boxes, scores, classes, 0.6, "diounms").tolist() == [0, 1]
    # a different class never suppresses
    other = torch.tensor([0, 1])
    assert sorted(nms_per_class(boxes, scores, other, 0.1, "greedynms").tolist()) == [0, 1]
    assert sorted(nms_per_class(boxes, scores, other, 0.1, "diounms").tolist()) == [0, 1]


def test_nms_of_overlapping_cells_by_kind():
    boxes = torch.tensor([[0, 0, 10, 10], [1, 1, 11, 11], [50, 50, 60, 60]], dtype=torch.float32)
    scores = torch.tensor([0.8, 0.9, 0.7])
    classes = torch.zeros(3, dtype=torch.int64)
    for kind in ("default", "greedynms", "diounms"):
        assert nms_per_class(boxes, scores, classes, 0.45, kind).tolist() == [1, 2]
    with pytest.raises(ValueError, match="nms kind 'soft'"):
        nms_per_class(boxes, scores, classes, 0.45, "soft")
