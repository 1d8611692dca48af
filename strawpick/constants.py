"""Numbers that several folders share, each named once with where it comes from.

The method paper (``docs/`` cite it as "the paper") states the robot's detector threshold, the
evaluation that scores the detector and the camera's resolution; darknet, whose YOLOv4 the
paper ran, fixes the NMS (IoU and DIoU exponent) and the threshold ``darknet detector map``
uses. Config dataclasses take these as their defaults, and CLIs take them from those configs or
from here; no other module retypes them. The planner's and controller's numbers (paper Section
2.3) are used in one place each and live in their config,
:mod:`strawpick.runtime.picking_config`.
"""

from __future__ import annotations

#: Score (objectness x class probability) a detection needs on the robot. Paper, Section 2.2.1:
#: "To avoid picking unripe strawberries, the confidence rate was set relatively high at 0.7".
DETECTION_CONFIDENCE = 0.7

#: Score an obstacle class's detection needs on the robot (every class of
#: ``PickingConfig.obstacle_classes``, "unripe"); the target class keeps DETECTION_CONFIDENCE.
#: Lower because an obstacle the detector misses is captured with the target, while a false
#: obstacle only costs a push. Chosen on the PR curve of the previous shipped model
#: (``zoo-2026.12-2``) on held-out synthetic scenes (``strawpick eval detector`` at 256 x 256 on
#: ``data synth --images 120 --sequences 0 --no-reid --seed 1000``; docs/perception.md,
#: "Per-class thresholds"): the rule is the highest threshold whose unripe recall reaches
#: RECALL_TARGET, else the one of the highest recall at PRECISION_FLOOR. That curve ended at
#: 51.5% recall, so the floor chose: 0.19 kept 27.2% of the unripe berries (97 of 357) at
#: 95.1% precision, where 0.7 kept 9.8% (35). On the current model's curve
#: (``zoo-2026.12-3``) the rule reaches the 80% target at 0.13 (80.1%, 77.3% precision); 0.19
#: stays: with the previous model, unripe boxes under it started to land on ripe detections
#: (per-class NMS does not suppress across classes; not rechecked for this model), and the
#: simulated suites were measured at 0.19: 78.4% recall
#: (280 of 357) at 80.5% precision (models/zoo/MODEL_CARD.md).
OBSTACLE_CONFIDENCE = 0.19

#: The recall of each class at which ``strawpick eval detector`` reports the threshold that
#: reaches it (and the precision there): the obstacles' recall the runtime aims for.
RECALL_TARGET = 0.8

#: The precision of each class at which ``strawpick eval detector`` reports the threshold of
#: the highest recall (the ripe precision the runtime aims for).
PRECISION_FLOOR = 0.95

#: The detector's class names of the berries picked and of those only avoided: the defaults of
#: ``PickingConfig.target_class`` / ``obstacle_classes`` (``runtime/class_roles.py`` maps a
#: model's names to them) and of the thresholds above in ``strawpick detect``.
TARGET_CLASS = "ripe"
OBSTACLE_CLASSES: tuple[str, ...] = ("unripe",)

#: IoU at which a detection matches a labelled box when average precision is computed. Paper,
#: Section 3.1.2: "The intersection over union (IOU) threshold for the evaluation was 0.5".
AP_IOU = 0.5

#: IoU above which non-maximum suppression drops the lower-scored box: darknet's
#: ``detector test`` / ``detector map`` default (``-nms 0.45``), not stated by the paper.
NMS_IOU = 0.45

#: Score threshold of ``darknet detector map`` (``-thresh 0.005``): low, so that the
#: precision-recall curve reaches far; the evaluation of a training run uses it.
EVAL_CONFIDENCE = 0.005

#: The camera's RGB and depth resolution, pixels. Paper, Section 2.2.1: "A resolution of
#: 640x480 pixels was used for both RGB and depth images" (the D435 on the robot).
IMAGE_WIDTH = 640
IMAGE_HEIGHT = 480

#: The exponent of the DIoU penalty in DIoU-NMS: darknet's ``[yolo]`` default ``beta_nms``
#: (``box_diounms``), which the cfg may override; the runtime's NMS falls back to it.
BETA_NMS = 0.6
