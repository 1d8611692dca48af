"""``strawpick model info|forward|convert`` and ``strawpick detect``: thin commands over the
library. torch is imported only inside the run functions, so ``strawpick --help`` stays fast.
Bad input raises a :class:`~strawpick.errors.StrawpickError`, shown as one line by
:func:`strawpick.cli.main`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from strawpick.cli import Command
from strawpick.constants import (
    DETECTION_CONFIDENCE,
    NMS_IOU,
    OBSTACLE_CLASSES,
    OBSTACLE_CONFIDENCE,
)
from strawpick.errors import InputFileError, UsageError, refuse_existing


def _add_cfg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cfg", required=True, help="a darknet cfg file, or the name of a bundled one"
    )


def _load_model(cfg: str | None, weights: str | None) -> Any:
    """A network from a cfg (path or bundled name) with .weights or a .pt checkpoint (a
    ``model convert`` checkpoint, or the ``last.pt`` / ``best.pt`` of ``train detector``)."""
    return _load_model_and_checkpoint(cfg, weights)[0]


def _load_model_and_checkpoint(cfg: str | None, weights: str | None) -> tuple[Any, dict[str, Any]]:
    """(network in eval mode, the checked .pt checkpoint dict or {} for .weights)."""
    from strawpick.models.checkpoint import load_detector, load_state_into
    from strawpick.models.darknet import Darknet
    from strawpick.models.weights import load_darknet_weights
    from strawpick.models.zoo import resolve_cfg

    if weights and weights.endswith(".pt"):
        loaded, data = load_detector(weights)
        if cfg is None:
            return loaded, data
        model = Darknet.from_file(str(resolve_cfg(cfg)))
        load_state_into(model, loaded.state_dict(), weights, data.get("cfg_source"))
        return model.eval(), data
    if cfg is None:
        raise UsageError("--cfg is needed with a .weights file")
    model = Darknet.from_file(str(resolve_cfg(cfg)))
    if weights:
        load_darknet_weights(model, weights)
    return model.eval(), {}


# --- model info -----------------------------------------------------------------------------


def _configure_info(parser: argparse.ArgumentParser) -> None:
    _add_cfg(parser)
    parser.add_argument("--json", action="store_true", help="print a JSON object instead")


def _run_info(args: argparse.Namespace) -> int:
    from strawpick.models.cfg import load_cfg
    from strawpick.models.summary import layer_table, totals
    from strawpick.models.zoo import resolve_cfg

    cfg = load_cfg(resolve_cfg(args.cfg))
    rows = layer_table(cfg)
    t = totals(rows)
    if args.json:
        layers = [
            {
                "index": r.index,
                "type": r.kind,
                "line": r.block.line,
                "input": list(r.input),
                "output": list(r.output),
                "params": r.params,
                "bflops": r.bflops,
                **{
                    k: getattr(r.block, k)
                    for k in ("filters", "size", "stride")
                    if hasattr(r.block, k)
                },
            }
            for r in rows
        ]
        report = {
            "cfg": cfg.source,
            "width": cfg.net.width,
            "height": cfg.net.height,
            "channels": cfg.net.channels,
            "layers": layers,
            "conv_layers": t.conv_layers,
            "params": t.params,
            "floats": t.floats,
            "weights_bytes": t.weights_bytes,
            "bflops": t.bflops,
        }
        print(json.dumps(report, indent=1))
        return 0
    print(f"{cfg.source}: {cfg.net.width} x {cfg.net.height} x {cfg.net.channels}")
    print("   i type     filters  size/strd / inputs    input             -> output")
    for r in rows:
        print(r.describe())
    print(
        f"Total: {len(rows)} layers, {t.conv_layers} convolutional, {t.params:,} parameters, "
        f".weights {t.weights_bytes:,} bytes, {t.bflops:.3f} BFLOPs"
    )
    return 0


# --- model forward --------------------------------------------------------------------------


def _configure_forward(parser: argparse.ArgumentParser) -> None:
    _add_cfg(parser)
    parser.add_argument("--weights", required=True, help="darknet .weights or a .pt checkpoint")
    parser.add_argument("--input", required=True, help="(3, H, W) float32 .npy, RGB / 255")
    parser.add_argument("--out", required=True, help="folder for the .npy outputs")
    parser.add_argument("--all-layers", action="store_true", help="also every layer's output")


def _run_forward(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from strawpick.models.yolo import yolo_activation

    try:
        x = np.load(args.input, allow_pickle=False)
    except (ValueError, EOFError) as exc:  # not a .npy file, a pickle, or a truncated one
        raise InputFileError(f"not a readable .npy array ({exc})", path=args.input) from None
    if not isinstance(x, np.ndarray) or x.ndim != 3 or x.dtype != np.float32:
        got = f"{x.shape} {x.dtype}" if isinstance(x, np.ndarray) else "an .npz archive"
        raise InputFileError(f"expected a (3, H, W) float32 array, got {got}", path=args.input)
    model = _load_model(args.cfg, args.weights)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        batch = torch.from_numpy(x)[None]
        raws = model(batch)
        for k, (raw, head) in enumerate(zip(raws, model.heads, strict=True)):
            stem = f"yolo{k}_L{head.index:03d}"
            np.save(out / f"{stem}_raw.npy", raw[0].numpy())
            np.save(out / f"{stem}_act.npy", yolo_activation(raw, head)[0].numpy())
            print(f"{stem}: {tuple(raw.shape[1:])} -> {out / stem}_raw.npy, _act.npy")
        if args.all_layers:
            for i, y in enumerate(model.forward_layers(batch)):
                np.save(out / f"layer_{i:03d}_{model.table[i].kind}.npy", y[0].numpy())
            print(f"{len(model.layers)} layer outputs -> {out}/layer_<iii>_<type>.npy")
    return 0


# --- model convert --------------------------------------------------------------------------


def _configure_convert(parser: argparse.ArgumentParser) -> None:
    _add_cfg(parser)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--weights", help="darknet .weights in (writes a .pt checkpoint)")
    source.add_argument("--checkpoint", help=".pt checkpoint in (writes darknet .weights)")
    parser.add_argument("--out", required=True, help="the file to write")
    parser.add_argument("--cutoff", type=int, default=None, help="only the first N layers")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")


def _run_convert(args: argparse.Namespace) -> int:
    from strawpick.models.checkpoint import load_state_into, read_checkpoint, save_checkpoint
    from strawpick.models.darknet import Darknet
    from strawpick.models.weights import WeightsHeader, load_darknet_weights, save_darknet_weights
    from strawpick.models.zoo import resolve_cfg

    source = Path(args.weights or args.checkpoint)
    if Path(args.out).resolve() == source.resolve():
        raise UsageError(f"--out {args.out} is the input file")
    refuse_existing(args.out, args.overwrite)
    model = Darknet.from_file(str(resolve_cfg(args.cfg)))
    if args.weights:
        # --cutoff reads the first N layers of a longer file, as darknet's load_weights_upto
        longer = args.cutoff is not None
        header = load_darknet_weights(model, args.weights, cutoff=args.cutoff, longer_ok=longer)
        save_checkpoint(model, args.out, seen=header.seen)
        held = "all" if args.cutoff is None else f"the first {args.cutoff}"
        print(f"{args.weights} ({held} layers) -> {args.out}")
    else:
        data = read_checkpoint(args.checkpoint)
        load_state_into(model, data["state_dict"], args.checkpoint, data.get("cfg_source"))
        header = WeightsHeader(seen=int(data.get("seen", 0)))
        path = save_darknet_weights(model, args.out, cutoff=args.cutoff, header=header)
        print(f"{args.checkpoint} -> {path} ({path.stat().st_size:,} bytes)")
    return 0


# --- detect ---------------------------------------------------------------------------------


def _size(text: str) -> tuple[int, int]:
    """``256`` or ``320x256`` (width x height) -> (width, height)."""
    parts = text.lower().split("x")
    try:
        w, h = (int(parts[0]), int(parts[0])) if len(parts) == 1 else (int(parts[0]), int(parts[1]))
    except (ValueError, IndexError):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected N or WxH, e.g. 256 or 320x256"
        ) from None
    if len(parts) > 2 or min(w, h) < 32 or w % 32 or h % 32:
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be multiples of 32")
    return w, h


def _configure_detect(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("images", nargs="+", help="image files")
    parser.add_argument(
        "--cfg",
        default=None,
        help="a darknet cfg file or bundled name (default: the shipped model's; a .pt "
        "checkpoint carries its own)",
    )
    parser.add_argument(
        "--weights",
        default=None,
        help="darknet .weights, or a .pt checkpoint: train detector's last.pt / best.pt or "
        "model convert's (default: the shipped model, models/zoo)",
    )
    parser.add_argument(
        "--size",
        type=_size,
        default=None,
        help="network input, N or WxH, multiples of 32 (default: 256 for the shipped model, "
        "a training checkpoint's width/height, else the cfg's [net] size)",
    )
    parser.add_argument(
        "--conf",
        type=float,
        default=DETECTION_CONFIDENCE,
        help="score threshold of every class but the obstacles (%(default)s, the robot's)",
    )
    parser.add_argument(
        "--obstacle-conf",
        type=float,
        default=OBSTACLE_CONFIDENCE,
        help=f"score threshold of the obstacle classes {', '.join(OBSTACLE_CLASSES)} "
        "(%(default)s, the robot's)",
    )
    parser.add_argument("--iou", type=float, default=NMS_IOU, help="NMS threshold (%(default)s)")
    parser.add_argument("--letterbox", action="store_true", help="keep the aspect ratio")
    parser.add_argument(
        "--names",
        default=None,
        help="class names file (default: a training checkpoint's names, else bundled)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=0,
        help="torch threads (default 0: automatic, 1 on a machine of 2 cores or fewer, where "
        "torch's one thread a core runs several times slower when anything else is busy; "
        "else torch's default capped at the cores the load average leaves free)",
    )
    parser.add_argument("--out", default="detections", help="output folder (./detections)")


def class_conf(names: tuple[str, ...], conf: float, obstacle_conf: float) -> dict[str, float]:
    """Class name -> score threshold as on the robot: ``obstacle_conf`` for a class named in
    :data:`strawpick.constants.OBSTACLE_CLASSES` (without case and surrounding blanks),
    ``conf`` for every other class."""
    obstacles = {n.strip().lower() for n in OBSTACLE_CLASSES}
    for value, flag in ((conf, "--conf"), (obstacle_conf, "--obstacle-conf")):
        if not 0.0 <= value <= 1.0:
            raise UsageError(f"{flag} {value}: a score threshold is in [0, 1]")
    return {n: obstacle_conf if n.strip().lower() in obstacles else conf for n in names}


def _run_detect(args: argparse.Namespace) -> int:
    import torch

    from strawpick.models.detect_files import detect_files
    from strawpick.models.inference import DetectOptions, default_threads
    from strawpick.models.zoo import (
        SHIPPED_CFG,
        SHIPPED_SIZE,
        SHIPPED_WEIGHTS,
        load_names,
        names_path,
    )

    shipped = args.weights is None
    if shipped and args.cfg is not None:
        raise UsageError("--cfg needs --weights (without both, the shipped model runs)")
    cfg = SHIPPED_CFG if shipped else args.cfg
    weights = str(SHIPPED_WEIGHTS) if shipped else args.weights
    model, data = _load_model_and_checkpoint(cfg, weights)
    size = args.size
    if size is None and shipped:
        size = SHIPPED_SIZE
    train_config = data.get("config") or {}
    if size is None and train_config.get("width") and train_config.get("height"):
        size = (int(train_config["width"]), int(train_config["height"]))
    threads = args.threads if args.threads > 0 else default_threads()
    torch.set_num_threads(threads)
    if args.names:
        names, where = load_names(args.names), args.names
    elif data.get("class_names"):
        names, where = tuple(data["class_names"]), weights
    else:
        names, where = load_names(names_path()), str(names_path())
    classes = model.heads[-1].classes
    if len(names) != classes:
        raise InputFileError(f"{len(names)} names, but the cfg has {classes} classes", path=where)
    thresholds = class_conf(names, args.conf, args.obstacle_conf)
    options = DetectOptions(
        conf=args.conf,
        class_conf=tuple(thresholds.values()),
        iou=args.iou,
        letterbox=args.letterbox,
        size=size,
    )
    net_w, net_h = size or (model.net.width, model.net.height)
    print(f"{weights}: {net_w} x {net_h} input, {threads} torch thread(s)")
    print("thresholds: " + ", ".join(f"{n!r} {t:g}" for n, t in thresholds.items()))
    out = Path(args.out)
    report: list[dict[str, Any]] = []
    for record in detect_files(model, args.images, names, options, out):
        report.append(record)
        n = len(record["detections"])
        print(f"{record['image']}: {n} detections -> {record['annotated']}")
    summary = {
        "cfg": cfg,
        "weights": weights,
        "size": [net_w, net_h],
        "threads": threads,
        "conf": args.conf,
        "class_conf": thresholds,
        "iou": args.iou,
        "letterbox": args.letterbox,
        "images": report,
    }
    (out / "detections.json").write_text(json.dumps(summary, indent=1))
    print(f"-> {out / 'detections.json'}")
    return 0


INFO = Command(_configure_info, _run_info)
FORWARD = Command(_configure_forward, _run_forward)
CONVERT = Command(_configure_convert, _run_convert)
DETECT = Command(_configure_detect, _run_detect)
