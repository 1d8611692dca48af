"""Detection datasets (YOLO txt, labelme, COCO), validation, conversion, augmentation, and
re-ID identity folders.

The detection-dataset API: :class:`Sample`, :class:`DetectionSet`, :func:`read_dataset`,
:func:`write_dataset` (see :mod:`strawpick.datasets.formats`). Augmentation and the torch
dataset live in their own modules and import torch / albumentations only there.
"""

from strawpick.datasets.formats import FORMATS, load_dataset, read_dataset, write_dataset
from strawpick.datasets.types import DatasetError, DetectionSet, Issue, Sample

__all__ = [
    "FORMATS",
    "DatasetError",
    "DetectionSet",
    "Issue",
    "Sample",
    "load_dataset",
    "read_dataset",
    "write_dataset",
]
