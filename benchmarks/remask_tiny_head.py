"""Move darknet yolov4-tiny weights to the re-masked cfg, where every anchor is in a mask.

darknet's yolov4-tiny.cfg puts anchors 3,4,5 on the stride-32 head and 1,2,3 on the stride-16
head, so anchor 0 (10 x 14) is in no mask. darknet makes a truth the responsibility of its best
anchor over all anchors, and of no prediction when that anchor is unowned: at 256 px, 72% of
the synthetic unripe berries had anchor 0 as their best and trained nothing
(``strawpick data anchors`` and ``strawpick train detector`` now warn of this). The re-masked
cfg gives the stride-16 head anchors 0,1,2.

The weights of the stride-16 head's output convolution are moved so that the predictions of
anchors 1 and 2 stay what they were (old slots 0 and 1 go to new slots 1 and 2). The new slot 0
(anchor 0) starts as a copy of the anchor-1 slot with its objectness bias at -10, so that it
predicts nothing until trained. The old anchor-3 slot of that head is dropped (anchor 3 stays on
the stride-32 head). Every other layer is copied as it is. Fine-tune the result::

    python benchmarks/remask_tiny_head.py --cfg NEW.cfg --weights OLD.weights --out INIT.weights

NEW.cfg: the old cfg with the stride-16 head's ``mask = 0,1,2`` (the bundled
yolov4-tiny-strawberry.cfg since ``zoo-2026.12-3``).
"""

from __future__ import annotations

import argparse

import torch

from strawpick.models.cfg import load_cfg
from strawpick.models.darknet import Darknet
from strawpick.models.weights import load_darknet_weights, save_darknet_weights


def remask(cfg: str, weights: str, out: str) -> str:
    model = Darknet(load_cfg(cfg))
    header = load_darknet_weights(model, weights)
    head = min(model.heads, key=lambda h: min(h.mask))  # the head that now owns anchor 0
    if tuple(head.mask) != (0, 1, 2):
        raise SystemExit(f"{cfg}: expected a head with mask 0,1,2, found {head.mask}")
    conv = model.layers[head.index - 1].conv
    per = conv.out_channels // 3
    slot = [slice(k * per, (k + 1) * per) for k in range(3)]
    with torch.no_grad():
        w, b = conv.weight.clone(), conv.bias.clone()
        for new, old in ((0, 0), (1, 0), (2, 1)):
            conv.weight[slot[new]] = w[slot[old]]
            conv.bias[slot[new]] = b[slot[old]]
        conv.bias[4] = -10.0  # slot 0's objectness
    save_darknet_weights(model, out, header=header)
    return f"layer {head.index - 1} re-masked to {head.mask} -> {out}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cfg", required=True, help="the re-masked cfg")
    parser.add_argument("--weights", required=True, help="weights trained with darknet's masks")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    print(remask(args.cfg, args.weights, args.out))


if __name__ == "__main__":
    main()
