"""``strawpick export bundle``: assemble and self-check the deployment bundle.

Every input is validated by loading it the way the runtime will (the ONNX files' metadata, the
configs through their dataclasses, the calibration through runtime.calibration), the configs
are written back in their canonical form, the manifest records checksums and versions, and the
finished folder is loaded with :func:`strawpick.runtime.bundle.load_bundle` before it is
reported done. See :mod:`strawpick.runtime.bundle` for the layout.
"""

from __future__ import annotations

import shutil
from pathlib import Path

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
    load_bundle,
    write_manifest,
)
from strawpick.runtime.calibration import load_extrinsic, save_extrinsic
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
) -> Bundle:
    """Write a bundle folder at ``out`` and return it loaded and verified.

    perception_config None -> PerceptionConfig defaults; picking_config None -> the bundled
    configs/runtime.yaml.
    """
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise BundleError(f"{out}: exists and is not empty (overwrite=True to replace)")
        shutil.rmtree(out)
    if read_meta(detector).kind != "detector":
        raise BundleError(f"{detector}: not a detector model")
    if descriptor is not None:
        check_appearance_model(Path(descriptor), Path(detector))
    perception = (
        load_yaml(PerceptionConfig, perception_config) if perception_config else PerceptionConfig()
    )
    picking: PickingConfig = load_picking_config(picking_config or default_config_path())
    extrinsic = load_extrinsic(calibration)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(detector, out / DETECTOR)
    if descriptor is not None:
        shutil.copyfile(descriptor, out / DESCRIPTOR)
    save_yaml(perception, out / PERCEPTION)
    save_yaml(picking, out / PICKING)
    save_extrinsic(extrinsic, out / CALIBRATION)
    write_manifest(out)
    return load_bundle(out)
