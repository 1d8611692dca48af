"""The torch network against darknet: parameter counts, .weights sizes, golden outputs."""

from pathlib import Path

import numpy as np
import pytest
import torch

from strawpick.models.cfg import load_cfg, parse_cfg
from strawpick.models.darknet import Darknet
from strawpick.models.summary import layer_table, totals
from strawpick.models.weights import load_darknet_weights
from strawpick.models.yolo import decode, yolo_activation

# darknet's own cfgs are copied into the fixtures; the 24 MB golden set stays in the shared
# reference data beside the repository (../shared), or where this machine keeps it
DARKNET_CFG = Path(__file__).resolve().parents[1] / "fixtures" / "darknet" / "cfg"
SHARED = next(
    (
        p
        for p in (
            Path(__file__).resolve().parents[3] / "shared" / "darknet",
            Path("/work/shared/darknet"),
        )
        if p.exists()
    ),
    Path("/work/shared/darknet"),
)
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "darknet"

# darknet's own counts (conv layers, trainable params, .weights bytes) for its cfgs.
DARKNET_COUNTS = {
    "yolov4": (110, 64_363_101, 257_717_640),
    "yolov4-tiny": (21, 6_056_606, 24_251_276),
    "yolov4-tiny-3l": (24, 6_327_453, 25_336_200),
    "yolov4-csp": (115, 52_921_437, 211_944_840),
    "yolov3": (75, 61_949_149, 248_007_048),
    "yolov3-tiny": (13, 8_852_366, 35_434_956),
    "yolov3-spp": (76, 62_998_749, 252_209_544),
}


def _shared_cfg(name: str) -> Path:
    return DARKNET_CFG / f"{name}.cfg"


@pytest.mark.parametrize("name", sorted(DARKNET_COUNTS))
def test_counts_equal_darknet(name):
    cfg = load_cfg(_shared_cfg(name))
    convs, params, nbytes = DARKNET_COUNTS[name]
    t = totals(layer_table(cfg))
    assert (t.conv_layers, t.params, t.weights_bytes) == (convs, params, nbytes)
    with torch.device("meta"):  # shapes only: no memory for 64 M parameters
        model = Darknet(cfg)
    assert sum(p.numel() for p in model.parameters()) == params
    stats = sum(b.numel() for n, b in model.named_buffers() if n.endswith(("_mean", "_var")))
    assert 20 + 4 * (params + stats) == nbytes
    with torch.device("meta"):  # every layer runs, at a non-square size, without data
        raws = model(torch.empty(1, 3, 192, 320))
    for raw, head in zip(raws, model.heads, strict=True):
        assert raw.shape == (
            1,
            len(head.mask),
            5 + head.classes,
            192 // head.stride,
            320 // head.stride,
        )


@pytest.mark.parametrize(("name", "bflops"), [("yolov4", 128.459), ("yolov4-tiny", 6.910)])
def test_bflops_equal_darknet_printout(name, bflops):
    assert totals(layer_table(load_cfg(_shared_cfg(name)))).bflops == pytest.approx(
        bflops, abs=5e-4
    )


def _golden(folder: Path, cfg_name: str, input_name: str, tol: float) -> None:
    model = Darknet(load_cfg(folder / f"{cfg_name}.cfg")).eval()
    load_darknet_weights(model, folder / f"{cfg_name}.weights")
    x = torch.from_numpy(np.load(folder / input_name))[None]
    with torch.no_grad():
        raws = model(x)
    assert len(raws) == len(model.heads) == 2
    for k, (raw, head) in enumerate(zip(raws, model.heads, strict=True)):
        want_raw = np.load(folder / f"yolo{k}_L{head.index:03d}_raw.npy")
        want_act = np.load(folder / f"yolo{k}_L{head.index:03d}_act.npy")
        assert raw.shape[1:] == want_raw.shape
        assert np.abs(raw[0].numpy() - want_raw).max() < tol
        assert np.abs(yolo_activation(raw, head)[0].numpy() - want_act).max() < tol


def test_micro_yolov4_golden_outputs():
    _golden(FIXTURES / "micro-yolov4", "micro-yolov4", "input_96x64.npy", 6e-5)


def test_yolov4_tiny_golden_outputs():
    folder = SHARED / "golden" / "yolov4-tiny-2c-256"
    if not (folder / "yolov4-tiny-2c-256.weights").exists():
        pytest.skip("yolov4-tiny golden data not present")
    _golden(folder, "yolov4-tiny-2c-256", "dog_256.npy", 1.4e-4)


def test_heads_describe_the_yolo_layers():
    model = Darknet(load_cfg(FIXTURES / "micro-yolov4" / "micro-yolov4.cfg"))
    h0, h1 = model.heads
    assert (h0.index, h0.stride, h0.grid, h0.mask) == (18, 8, (8, 12), (3, 4, 5))
    assert (h1.index, h1.stride, h1.grid, h1.scale_x_y) == (25, 4, (16, 24), 1.2)
    assert h0.masked_anchors == ((81.0, 82.0), (135.0, 169.0), (344.0, 319.0))
    assert (h0.iou_normalizer, h0.iou_loss, h0.iou_thresh, h0.max_delta) == (0.07, "ciou", 0.213, 5)
    assert model.net.width == 96 and model.cfg_text.startswith("# A small network")


def test_non_square_input_and_all_layers():
    model = Darknet(load_cfg(FIXTURES / "micro-yolov4" / "micro-yolov4.cfg")).eval()
    x = torch.rand(2, 3, 32, 128)
    with torch.no_grad():
        raws = model(x)
        every = model.forward_layers(x)
    assert [tuple(r.shape) for r in raws] == [(2, 3, 7, 4, 16), (2, 3, 7, 8, 32)]
    assert len(every) == len(model.layers)
    torch.testing.assert_close(every[18], yolo_activation(raws[0], model.heads[0]))
    assert every[9].shape == every[8].shape  # stride-1 SPP maxpool keeps the size


def test_maxpool_pads_floor_left_ceil_right_with_minus_inf():
    cfg = parse_cfg("[net]\nwidth=4\nheight=1\nchannels=1\n[maxpool]\nsize=2\nstride=1\n")
    model = Darknet(cfg)
    x = torch.tensor([[[[-5.0, -1.0, -7.0, -3.0]]]])
    y = model.forward_layers(x)[0]
    # padding 1: nothing on the left, one -inf cell on the right that never wins
    assert y.flatten().tolist() == [-1.0, -1.0, -3.0, -3.0]


def test_route_groups_slice_each_input_separately():
    cfg = parse_cfg(
        "[net]\nwidth=2\nheight=2\nchannels=4\n[maxpool]\nsize=1\nstride=1\n"
        "[maxpool]\nsize=1\nstride=1\n[route]\nlayers=0,1\ngroups=2\ngroup_id=1\n"
    )
    model = Darknet(cfg)
    x = torch.arange(16.0).view(1, 4, 2, 2)
    y = model.forward_layers(x)[2]
    assert y.shape == (1, 4, 2, 2)
    torch.testing.assert_close(y, torch.cat([x[:, 2:], x[:, 2:]], dim=1))


def test_mish_is_darknets_thresholded_mish_and_leaky_slope():
    from strawpick.models.layers import activate

    x = torch.linspace(-40.0, 40.0, 8001, dtype=torch.float64)
    softplus = torch.where(x > 20, x, torch.where(x < -20, torch.exp(x), torch.log1p(torch.exp(x))))
    darknet = (x * torch.tanh(softplus)).float()
    torch.testing.assert_close(activate(x.float(), "mish"), darknet, atol=2e-6, rtol=1e-6)
    assert activate(torch.tensor([-1.0]), "leaky").item() == pytest.approx(-0.1)
    assert activate(torch.tensor([0.3]), "logistic").item() == pytest.approx(1 / (1 + np.exp(-0.3)))


def test_heads_agree_with_darknet_meta():
    folder = FIXTURES / "micro-yolov4"
    model = Darknet(load_cfg(folder / "micro-yolov4.cfg"))
    lines = [ln.split() for ln in (folder / "meta.txt").read_text().splitlines()]
    metas = [ln for ln in lines if ln and ln[0] == "yolo"]
    assert len(metas) == len(model.heads)
    for meta, head in zip(metas, model.heads, strict=True):
        fields = dict(zip(meta[2:14:2], meta[3:15:2], strict=True))
        assert int(fields["layer"]) == head.index
        assert (int(fields["h"]), int(fields["w"])) == head.grid
        assert float(fields["scale_x_y"]) == head.scale_x_y
        mask = meta[meta.index("mask") + 1 : meta.index("anchors")]
        assert tuple(int(m) for m in mask) == head.mask
        anchors = [tuple(float(v) for v in a.split(",")) for a in meta[meta.index("anchors") + 1 :]]
        assert tuple(anchors) == head.masked_anchors


def test_decode_follows_darknet_box_formula():
    model = Darknet(load_cfg(FIXTURES / "micro-yolov4" / "micro-yolov4.cfg"))
    head = model.heads[0]
    raw = torch.zeros(1, 3, 7, 8, 12)
    raw[0, 1, 0, 2, 5] = 0.4  # x logit at row 2, column 5, anchor 1 of the mask
    raw[0, 1, 2, 2, 5] = 0.3  # w
    boxes, obj, cls = decode([raw], [head], 96, 64)
    i = 1 * 8 * 12 + 2 * 12 + 5
    s = head.scale_x_y
    cx = (5 + s / (1 + np.exp(-0.4)) - (s - 1) / 2) / 12 * 96
    w = np.exp(0.3) * 135.0
    assert boxes[0, i, 0].item() == pytest.approx(cx - w / 2, rel=1e-5)
    assert boxes[0, i, 2].item() == pytest.approx(cx + w / 2, rel=1e-5)
    assert obj.shape == (1, 288) and cls.shape == (1, 288, 2)
    assert obj[0, i].item() == pytest.approx(0.5)


def test_decode_new_coords():
    text = (
        "[net]\nwidth=32\nheight=32\nchannels=3\n[convolutional]\nfilters=6\nsize=1\n"
        "stride=32\nactivation=logistic\n[yolo]\nmask=0\nanchors=10,20\nclasses=1\n"
        "num=1\nnew_coords=1\nscale_x_y=2.0\n"
    )
    head = Darknet(parse_cfg(text)).heads[0]
    raw = torch.full((1, 1, 6, 1, 1), 0.75)
    act = yolo_activation(raw, head)
    assert act[0, 0, 0, 0, 0].item() == pytest.approx(2 * 0.75 - 0.5)  # no logistic
    boxes, obj, _ = decode([raw], [head], 32, 32)
    w = 0.75**2 * 4 * 10
    assert boxes[0, 0, 2].item() - boxes[0, 0, 0].item() == pytest.approx(w)
    assert obj[0, 0].item() == pytest.approx(0.75)
