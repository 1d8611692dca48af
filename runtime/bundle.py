"""The deployment bundle: what the robot computer runs, checked before it is used.

A bundle is a folder::

    manifest.json       format, versions, and the sha256 and size of every file below
    detector.onnx       the detector (strawpick metadata inside)
    descriptor.onnx     the appearance model (optional: without it Deep SORT runs on motion): a
                        crop descriptor, or an embedding head on detector.onnx's feature map
    perception.yaml     PerceptionConfig: detector thresholds and threads, tracker, localisation
    picking.yaml        PickingConfig: method, gripper, planner, control, arm
    calibration.yaml    the camera -> arm extrinsic (strawpick.runtime.calibration format),
                        and those of the robot's other cameras (``extra_cameras``) if it has more

:func:`load_bundle` refuses a bundle whose manifest is of another format version, that was made
by a strawpick of another major.minor version, any of whose files is missing or has another
checksum, or whose models' metadata (model version, training-config hash, metadata format)
differ from what the manifest recorded, or whose detector's class names cannot be mapped to the
target and the obstacles of ``picking.yaml`` (:mod:`strawpick.runtime.class_roles`; the loaded
bundle's ``roles`` says which class it picks). ``strawpick export bundle`` writes it
(:func:`write_manifest` is the one writer of the manifest).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from strawpick import __version__
from strawpick.atomic import atomic_write
from strawpick.config import ConfigError, load_yaml
from strawpick.errors import StrawpickError
from strawpick.runtime.calibration import CalibrationError, load_extrinsics
from strawpick.runtime.class_roles import ClassRoles, ClassRolesError, class_roles
from strawpick.runtime.hardware import Camera
from strawpick.runtime.onnx_meta import MetadataError, ModelMeta, read_meta
from strawpick.runtime.perception import PerceptionConfig, PerceptionLoop
from strawpick.runtime.picking_config import PickingConfig, load_picking_config

BUNDLE_FORMAT = "strawpick-bundle"
BUNDLE_FORMAT_VERSION = 1
MANIFEST = "manifest.json"
DETECTOR, DESCRIPTOR = "detector.onnx", "descriptor.onnx"
PERCEPTION, PICKING, CALIBRATION = "perception.yaml", "picking.yaml", "calibration.yaml"


class BundleError(StrawpickError, ValueError):
    """A bundle the runtime refuses; the message names the file and what is wrong."""


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def _model_entry(meta: ModelMeta) -> dict[str, Any]:
    return {
        "model_version": meta.model_version,
        "train_config_hash": meta.train_config_hash,
        "meta_format_version": meta.format_version,
        "precision": meta.precision,
    }


def write_manifest(folder: Path) -> dict[str, Any]:
    """Checksum every bundle file present in ``folder`` and write its manifest.json."""
    files = [
        n for n in (DETECTOR, DESCRIPTOR, PERCEPTION, PICKING, CALIBRATION) if (folder / n).exists()
    ]
    manifest: dict[str, Any] = {
        "format": BUNDLE_FORMAT,
        "format_version": BUNDLE_FORMAT_VERSION,
        "strawpick_version": __version__,
        "files": {
            n: {"sha256": sha256_file(folder / n), "bytes": (folder / n).stat().st_size}
            for n in files
        },
        "models": {
            n: _model_entry(read_meta(folder / n)) for n in (DETECTOR, DESCRIPTOR) if n in files
        },
    }
    atomic_write(folder / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True))
    return manifest


@dataclass(frozen=True)
class Bundle:
    """A verified bundle. descriptor_path None when the bundle has no descriptor. roles: which
    of the detector's classes is picked and which are obstacles. camera_to_arm: the first
    camera's extrinsic; extra_cameras_to_arm: the other cameras' (empty with one camera)."""

    folder: Path
    manifest: Mapping[str, Any]
    detector_path: Path
    descriptor_path: Path | None
    perception: PerceptionConfig
    picking: PickingConfig
    camera_to_arm: np.ndarray
    roles: ClassRoles
    extra_cameras_to_arm: tuple[np.ndarray, ...] = ()


def _major_minor(version: str) -> tuple[str, ...]:
    return tuple(version.split(".")[:2])


def read_manifest(folder: Path) -> dict[str, Any]:
    path = folder / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise BundleError(f"{path}: no manifest (not a strawpick bundle?)") from None
    except json.JSONDecodeError as exc:
        raise BundleError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != BUNDLE_FORMAT:
        raise BundleError(f"{path}: format is not {BUNDLE_FORMAT!r}")
    if manifest.get("format_version") != BUNDLE_FORMAT_VERSION:
        raise BundleError(
            f"{path}: format_version {manifest.get('format_version')!r}, this strawpick reads "
            f"{BUNDLE_FORMAT_VERSION}"
        )
    made_by = str(manifest.get("strawpick_version", "?"))
    if _major_minor(made_by) != _major_minor(__version__):
        raise BundleError(
            f"{path}: made by strawpick {made_by}, this is {__version__} (major.minor must match)"
        )
    return manifest


def verify_files(folder: Path, manifest: Mapping[str, Any]) -> None:
    """Every file the manifest lists exists with its checksum; the required ones are listed."""
    files = manifest.get("files", {})
    for required in (DETECTOR, PERCEPTION, PICKING, CALIBRATION):
        if required not in files:
            raise BundleError(f"{folder / MANIFEST}: lists no {required}")
    for name, entry in files.items():
        path = folder / name
        if not path.is_file():
            raise BundleError(f"{path}: listed in the manifest but missing")
        digest = sha256_file(path)
        if digest != entry.get("sha256"):
            raise BundleError(
                f"{path}: checksum {digest[:12]}... does not match the manifest's "
                f"{str(entry.get('sha256'))[:12]}... (file changed after the bundle was made)"
            )


def verify_models(folder: Path, manifest: Mapping[str, Any]) -> None:
    """The models' own metadata agree with the versions the manifest recorded."""
    for name, recorded in manifest.get("models", {}).items():
        try:
            actual = _model_entry(read_meta(folder / name))
        except MetadataError as exc:
            raise BundleError(str(exc)) from None
        for key, value in recorded.items():
            if actual.get(key) != value:
                raise BundleError(
                    f"{folder / name}: {key} is {actual.get(key)!r}, the manifest says {value!r}"
                )


def check_appearance_model(descriptor: Path, detector: Path) -> None:
    """Raise BundleError unless ``descriptor`` is a crop descriptor, or an embedding head
    trained on ``detector`` (:func:`strawpick.runtime.embedding.check_head_matches`)."""
    from strawpick.runtime.embedding import check_head_matches

    try:
        meta = read_meta(descriptor)
        if meta.kind == "embedding_head":
            check_head_matches(meta, read_meta(detector), str(descriptor))
        elif meta.kind != "descriptor":
            raise MetadataError(f"{descriptor}: a {meta.kind} model, not an appearance model")
    except MetadataError as exc:
        raise BundleError(str(exc)) from None


def load_bundle(folder: str | Path) -> Bundle:
    """Verify and load a bundle (see the module doc for what is refused)."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    verify_files(folder, manifest)
    verify_models(folder, manifest)
    try:
        perception = load_yaml(PerceptionConfig, folder / PERCEPTION)
        picking = load_picking_config(folder / PICKING)
        camera_to_arm, *extra = load_extrinsics(folder / CALIBRATION)
    except (ConfigError, CalibrationError) as exc:
        raise BundleError(str(exc)) from None
    roles = detector_roles(folder / DETECTOR, picking, perception)
    has_descriptor = DESCRIPTOR in manifest["files"]
    if has_descriptor:
        check_appearance_model(folder / DESCRIPTOR, folder / DETECTOR)
    return Bundle(
        folder,
        manifest,
        folder / DETECTOR,
        folder / DESCRIPTOR if has_descriptor else None,
        perception,
        picking,
        camera_to_arm,
        roles,
        tuple(extra),
    )


def detector_roles(
    detector: Path, picking: PickingConfig, perception: PerceptionConfig
) -> ClassRoles:
    """The class roles of ``detector``'s class names under ``picking``'s target and obstacle
    names; BundleError naming the file when they cannot be mapped or ``perception.ripe_class``
    names another index."""
    try:
        roles = class_roles(
            read_meta(detector).class_names,
            picking.target_class,
            picking.obstacle_classes,
            str(detector),
        )
    except (MetadataError, ClassRolesError) as exc:
        raise BundleError(str(exc)) from None
    if perception.ripe_class is not None and perception.ripe_class != roles.target:
        raise BundleError(
            f"{detector}: {PERCEPTION} sets ripe_class {perception.ripe_class}, but the "
            f"model's class names {list(roles.names)} make class {roles.target} the target"
        )
    return roles


def perception_loop(
    bundle: Bundle, camera: Camera, extra_cameras: Sequence[Camera] = ()
) -> PerceptionLoop:
    """The perception loop a bundle describes, on ``camera`` (ONNX detector and descriptor).

    ``extra_cameras``: the robot's other cameras, one per extrinsic the bundle's calibration
    lists after the first (:attr:`Bundle.extra_cameras_to_arm`); their views are fused with
    the first's (:mod:`strawpick.runtime.fusion`). Fewer given than calibrated runs on those
    given (none: the first camera alone); more is a BundleError."""
    if len(extra_cameras) > len(bundle.extra_cameras_to_arm):
        raise BundleError(
            f"{bundle.folder / CALIBRATION}: calibrates {1 + len(bundle.extra_cameras_to_arm)} "
            f"camera(s), {1 + len(extra_cameras)} given"
        )
    from strawpick.runtime.detector import OnnxDetector
    from strawpick.runtime.embedding import appearance_model

    config = bundle.perception
    detector = OnnxDetector(bundle.detector_path, config.detector, roles=bundle.roles)
    descriptor = None
    if bundle.descriptor_path is not None and config.use_descriptor:
        descriptor = appearance_model(
            bundle.descriptor_path, detector, config.descriptor_threads, config.detector.providers
        )
    return PerceptionLoop(
        camera,
        detector,
        bundle.camera_to_arm,
        config,
        descriptor,
        detector.class_names,
        bundle.roles,
        list(zip(extra_cameras, bundle.extra_cameras_to_arm, strict=False)),
    )


def perception_from_bundle(
    folder: str | Path,
    camera: Camera,
    camera_to_arm: np.ndarray,
    extra_views: Sequence[tuple[Camera, np.ndarray]] = (),
) -> PerceptionLoop:
    """The loop of a verified deployment bundle (:func:`load_bundle`) on ``camera``, with
    ``camera_to_arm`` (4, 4) in place of the bundle's calibration, and ``extra_views`` (each
    a camera and its (4, 4) extrinsic) in place of the bundle's other cameras.

    Frames carry their own timestamps; the simulated runner charges its fixed latency itself.
    """
    bundle = replace(
        load_bundle(folder),
        camera_to_arm=np.asarray(camera_to_arm, np.float64),
        extra_cameras_to_arm=tuple(np.asarray(t, np.float64) for _, t in extra_views),
    )
    return perception_loop(bundle, camera, [cam for cam, _ in extra_views])
