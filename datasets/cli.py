"""``strawpick data ...`` commands: convert, check, split, stats, show, anchors.

Each is a few lines over the library; a dataset with errors stops the command with the list of
problems, shown by :func:`strawpick.cli.main` with exit status 2 (``check`` prints every problem
and exits 2 when there are errors).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from strawpick.cli import Command
from strawpick.errors import EXIT_BAD_INPUT, UsageError

if TYPE_CHECKING:
    from strawpick.datasets.check import CheckReport
    from strawpick.datasets.types import DetectionSet

FORMAT_CHOICES = ("yolo", "labelme", "coco", "yolo-yaml")
WRITE_CHOICES = ("yolo", "labelme", "coco")


def _add_dataset(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, help="dataset folder (or .data / COCO .json file)")
    parser.add_argument("--format", choices=FORMAT_CHOICES, help="dataset format (default: detect)")
    _add_allow_empty(parser)
    _add_class_map(parser)


def _add_allow_empty(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--allow-empty-shapes",
        action="store_true",
        help="drop labelme shapes that give no box (default: an error)",
    )


def _add_class_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--class-map",
        action="append",
        default=[],
        metavar="SRC=NAME[,...]",
        help="keep and rename classes, by id or name (e.g. 0=ripe; SRC=- drops one); the "
        "result has strawpick's classes ripe, unripe first, unmapped classes are dropped",
    )


def _class_map(args: argparse.Namespace) -> dict[str, str]:
    from strawpick.datasets.class_map import parse_class_map

    return parse_class_map(args.class_map)


def _read(args: argparse.Namespace, split: str = "all") -> DetectionSet:
    from strawpick.datasets.formats import read_dataset

    ds = read_dataset(
        args.dataset, args.format, _class_map(args), allow_empty_shapes=args.allow_empty_shapes
    )
    return ds.subset(split) if split != "all" else ds


# --- convert --------------------------------------------------------------------------------


def _convert_configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="src_fmt", choices=FORMAT_CHOICES, help="default: detect")
    p.add_argument("--to", dest="dst_fmt", choices=WRITE_CHOICES, required=True)
    _add_class_map(p)
    p.add_argument("src", type=Path, help="dataset folder, .data, COCO .json or data.yaml")
    p.add_argument("dst", type=Path, help="new output folder (must not exist or be empty)")
    _add_allow_empty(p)


def _convert_run(args: argparse.Namespace) -> int:
    from strawpick.datasets.formats import convert

    ds = convert(
        args.src,
        args.dst,
        args.src_fmt,
        args.dst_fmt,
        _class_map(args),
        allow_empty_shapes=args.allow_empty_shapes,
    )
    n = sum(len(s.classes) for s in ds.samples)
    print(f"wrote {len(ds.samples)} images, {n} boxes as {args.dst_fmt} to {args.dst}")
    return 0


# --- check ----------------------------------------------------------------------------------


def _check_configure(p: argparse.ArgumentParser) -> None:
    _add_dataset(p)
    p.add_argument(
        "--fix", type=Path, metavar="OUT", help="write a repaired copy to new folder OUT"
    )
    p.add_argument("--cfg", type=Path, help="also check the class count against this darknet cfg")


def _check_run(args: argparse.Namespace) -> int:
    from strawpick.datasets.check import check_dataset, fix_dataset

    if args.fix is None:
        report = check_dataset(
            args.dataset,
            args.format,
            progress=True,
            allow_empty_shapes=args.allow_empty_shapes,
            class_map=_class_map(args),
        )
        print(report.format())
        return 0 if report.ok and _classes_match(args, report) else EXIT_BAD_INPUT
    report, changes = fix_dataset(
        args.dataset,
        args.fix,
        args.format,
        progress=True,
        allow_empty_shapes=args.allow_empty_shapes,
        class_map=_class_map(args),
    )
    print(report.format())
    print(f"\n--fix: {len(changes)} changes written to {args.fix}:")
    for change in changes:
        print(f"  {change}")
    after = check_dataset(args.fix, allow_empty_shapes=args.allow_empty_shapes)
    print(after.format())
    return 0 if after.ok and _classes_match(args, after) else EXIT_BAD_INPUT


def _classes_match(args: argparse.Namespace, report: CheckReport) -> bool:
    """With ``--cfg``: print an error and return False when the class counts differ."""
    if args.cfg is None:
        return True
    from strawpick.models.cfg import load_cfg
    from strawpick.models.zoo import resolve_cfg

    counts = {y.classes for y in load_cfg(resolve_cfg(args.cfg)).yolo_layers}
    n = len(report.boxes_per_class)
    if counts == {n}:
        print(f"{args.cfg}: classes={n}, as in the dataset")
        return True
    print(
        f"error: {args.cfg}:classes: the cfg's [yolo] layers have classes={sorted(counts)} but "
        f"the dataset has {n} ({', '.join(report.boxes_per_class)})"
    )
    return False


# --- split ----------------------------------------------------------------------------------


def _split_configure(p: argparse.ArgumentParser) -> None:
    _add_dataset(p)
    p.add_argument("--valid-fraction", type=float, help="fraction of images for validation")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--train-list", type=Path, help="file listing the training images")
    p.add_argument("--valid-list", type=Path, help="file listing the validation images")
    p.add_argument("--overwrite", action="store_true", help="replace existing train/valid lists")


def _split_run(args: argparse.Namespace) -> int:
    from strawpick.datasets.formats import detect_format
    from strawpick.datasets.split import split_by_lists, split_by_ratio, write_split

    by_lists = args.train_list is not None or args.valid_list is not None
    if by_lists == (args.valid_fraction is not None):
        raise UsageError("give either --valid-fraction or both --train-list and --valid-list")
    if by_lists and (args.train_list is None or args.valid_list is None):
        raise UsageError("--train-list and --valid-list go together")
    if (args.format or detect_format(args.dataset)) == "yolo-yaml":
        raise UsageError(
            f"{args.dataset}: a data.yaml export's splits are its folders; convert it "
            "(strawpick data convert --to yolo) and split the converted folder"
        )
    ds = _read(args)
    if by_lists:
        ds = split_by_lists(ds, args.train_list, args.valid_list)
    else:
        ds = split_by_ratio(ds, args.valid_fraction, args.seed)
    written = write_split(ds, args.format or detect_format(args.dataset), overwrite=args.overwrite)
    sizes = ", ".join(f"{k} {len(v)}" for k, v in ds.splits.items())
    print(f"split {ds.root}: {sizes}; wrote {', '.join(p.name for p in written)}")
    return 0


# --- stats / show ---------------------------------------------------------------------------


def _stats_configure(p: argparse.ArgumentParser) -> None:
    _add_dataset(p)
    p.add_argument("--out", type=Path, default=Path("data-stats.png"), help="PNG to write")


def _stats_run(args: argparse.Namespace) -> int:
    from strawpick.datasets.stats import class_stats, format_stats, plot_stats

    ds = _read(args)
    stats = class_stats(ds)
    print(format_stats(ds, stats))
    print(f"wrote {plot_stats(ds, stats, args.out)}")
    return 0


def _show_configure(p: argparse.ArgumentParser) -> None:
    _add_dataset(p)
    p.add_argument("--out", type=Path, default=Path("data-show.png"), help="PNG to write")
    p.add_argument("--max", type=int, default=16, help="images on the sheet")
    p.add_argument("--split", default="all", help="train, valid or all")
    p.add_argument("--tile", type=int, default=256, help="tile size in pixels")


def _show_run(args: argparse.Namespace) -> int:
    from strawpick.datasets.show import contact_sheet

    ds = _read(args, args.split)
    print(f"wrote {contact_sheet(ds, args.out, max_images=args.max, tile=args.tile)}")
    return 0


# --- anchors --------------------------------------------------------------------------------


def _anchors_configure(p: argparse.ArgumentParser) -> None:
    _add_dataset(p)
    p.add_argument("--cfg", type=Path, required=True, help="darknet cfg to take the sizes from")
    p.add_argument("--out", type=Path, help="cfg to write with the new anchors (default: print)")
    p.add_argument("--num-clusters", "-k", type=int, help="number of anchors (default: cfg num)")
    p.add_argument("--width", type=int, help="network width (default: the cfg's)")
    p.add_argument("--height", type=int, help="network height (default: the cfg's)")
    p.add_argument("--split", default="train", help="images to use: train (default) or all")
    p.add_argument("--seed", type=int, default=0)


def _anchors_run(args: argparse.Namespace) -> int:
    import numpy as np

    from strawpick.datasets.anchors import (
        box_sizes,
        calc_anchors,
        iou_wh,
        unowned_warning,
        write_cfg_anchors,
    )
    from strawpick.models.cfg import load_cfg
    from strawpick.models.zoo import resolve_cfg

    cfg_file = resolve_cfg(args.cfg)  # a file, or a bundled cfg's name
    cfg = load_cfg(cfg_file)
    ds = _read(args)
    used = "all images"
    if args.split != "all" and args.split in ds.splits:
        ds, used = ds.subset(args.split), f"the {args.split} split"
    width, height = args.width or cfg.net.width, args.height or cfg.net.height
    k = args.num_clusters or cfg.yolo_layers[0].num
    result = calc_anchors(ds, k, width, height, seed=args.seed)
    print(
        f"{result.n_boxes} boxes of {len(ds.samples)} images ({used}), {k} anchors at "
        f"{width}x{height} "
        f"({result.iterations} k-means rounds), avg IoU = {100 * result.avg_iou:.2f} %"
    )
    print(f"anchors = {result.cfg_value(width)}")
    current = np.asarray(cfg.yolo_layers[0].anchors, float)
    sizes = box_sizes(ds, width, height)
    kept = float(np.mean(np.max(iou_wh(sizes, current), axis=1))) if len(sizes) else float("nan")
    print(
        f"the cfg's own anchors: avg IoU = {100 * kept:.2f} % on the same boxes "
        "(a model trained with them, such as the shipped one, needs them: keep them when "
        "fine-tuning it)"
    )
    masks = [tuple(y.mask) for y in cfg.yolo_layers]
    for which, anchors in (("the cfg's", current), ("the new", result.anchors)):
        warning = unowned_warning(sizes, anchors, masks) if len(anchors) == len(current) else ""
        if warning:
            print(f"warning: with {which} anchors and masks, {warning}")
    if args.out is not None:
        print(f"wrote {write_cfg_anchors(cfg_file, args.out, result, width)}")
    return 0


CONVERT = Command(_convert_configure, _convert_run)
CHECK = Command(_check_configure, _check_run)
SPLIT = Command(_split_configure, _split_run)
STATS = Command(_stats_configure, _stats_run)
SHOW = Command(_show_configure, _show_run)
ANCHORS = Command(_anchors_configure, _anchors_run)
