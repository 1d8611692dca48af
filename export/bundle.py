"""``strawpick export bundle``: assemble and self-check the deployment bundle.

Every input is validated by loading it the way the runtime will (the ONNX files' metadata, the
configs through their dataclasses, the calibration through runtime.calibration), the configs
are written back in their canonical form, the manifest records checksums and versions, and the
finished folder is loaded with :func:`strawpick.runtime.bundle.load_bundle` before it is
reported done. See :mod:`strawpick.runtime.bundle` for the layout.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from strawpick.atomic import atomic_dir
from strawpick.config import load_yaml, save_yaml
from strawpick.runtime.bundle import (
    CALIBRATION,
    DESCRIPTOR,
    DETECTOR,
    PERCEPTION,
    PICKING,
    Bundle,
    BundleError,
    check_appearance_model,
    detector_roles,
    load_bundle,
    write_manifest,
)
from strawpick.runtime.calibration import load_extrinsic, load_extrinsics, save_extrinsics
from strawpick.runtime.detector import OnnxDetector
from strawpick.runtime.onnx_meta import read_meta
from strawpick.runtime.perception import PerceptionConfig
from strawpick.runtime.picking_config import (
    PickingConfig,
    default_config_path,
    load_picking_config,
)


def make_bundle(
    out: str | Path,
    detector: str | Path,
    calibration: str | Path,
    descriptor: str | Path | None = None,
    perception_config: str | Path | None = None,
    picking_config: str | Path | None = None,
    overwrite: bool = False,
    second_calibration: str | Path | None = None,
) -> Bundle:
    """Write a bundle folder at ``out`` and return it loaded and verified.

    perception_config None -> PerceptionConfig defaults; picking_config None -> the bundled
    configs/runtime.yaml. second_calibration: a second camera's calibration file (its
    ``camera_to_arm``), added after ``calibration``'s cameras in the bundle's calibration.yaml.
    """
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not overwrite:
        raise BundleError(f"{out}: exists and is not empty (overwrite=True to replace)")
    if read_meta(detector).kind != "detector":
        raise BundleError(f"{detector}: not a detector model")
    if descriptor is not None:
        check_appearance_model(Path(descriptor), Path(detector))
    perception = (
        load_yaml(PerceptionConfig, perception_config) if perception_config else PerceptionConfig()
    )
    picking: PickingConfig = load_picking_config(picking_config or default_config_path())
    extrinsics = list(load_extrinsics(calibration))
    if second_calibration is not None:
        extrinsics.append(load_extrinsic(second_calibration))
    detector_roles(Path(detector), picking, perception)  # names it cannot map: refused first
    # built and verified beside ``out``, then renamed over it: an old bundle (which may hold
    # the inputs) is replaced only by a complete, verified one, and a failure leaves no folder
    with atomic_dir(out, overwrite=True) as tmp:
        shutil.copyfile(detector, tmp / DETECTOR)
        if descriptor is not None:
            shutil.copyfile(descriptor, tmp / DESCRIPTOR)
        save_yaml(perception, tmp / PERCEPTION)
        save_yaml(picking, tmp / PICKING)
        save_extrinsics(extrinsics, tmp / CALIBRATION)
        write_manifest(tmp)
        load_bundle(tmp)
    return load_bundle(out)


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


@dataclass(frozen=True)
class DetectorCheck:
    """The bundle's detector run on a folder of images at the bundle's own thresholds."""

    folder: Path
    n_images: int
    per_class: dict[str, int]
    images_with_berries: int

    @property
    def berries(self) -> int:
        return sum(self.per_class.values())

    def line(self) -> str:
        classes = ", ".join(f"{n} {name}" for name, n in self.per_class.items())
        return (
            f"detector on {self.n_images} images from {self.folder}: {self.berries} berries "
            f"({classes}), {self.images_with_berries} of {self.n_images} images with a berry"
        )


def check_detector(bundle: Bundle, images: str | Path, limit: int = 16) -> DetectorCheck:
    """Run the bundle's detector (its perception.yaml thresholds) on up to ``limit`` images of
    ``images`` (recursive, sorted) and count what it sees; a folder without images is a
    BundleError."""
    folder = Path(images)
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    if not folder.is_dir() or not files:
        raise BundleError(f"{folder}: no {'/'.join(IMAGE_SUFFIXES)} images to check the detector")
    detector = OnnxDetector(bundle.detector_path, bundle.perception.detector, roles=bundle.roles)
    names = detector.class_names
    counts = np.zeros(len(names), np.int64)
    with_berries = 0
    for path in files[:limit]:
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise BundleError(f"{path}: cannot read the image")
        dets = detector.detect(np.ascontiguousarray(bgr[:, :, ::-1]))
        counts += np.bincount(dets.classes, minlength=len(names))[: len(names)]
        with_berries += len(dets.classes) > 0
    per_class = {name: int(n) for name, n in zip(names, counts, strict=True)}
    return DetectorCheck(folder, min(len(files), limit), per_class, with_berries)
