#!/usr/bin/env bash
# Train the model strawpick ships in models/zoo/: yolov4-tiny-strawberry and the Deep SORT
# descriptor, on the project's own synthetic data, with the project's own commands.
#
#   benchmarks/train_zoo_model.sh                 # the defaults below, into runs/zoo
#   IMAGES=400 STEPS=50 benchmarks/train_zoo_model.sh   # a quick rehearsal
#
# Stages (each is one strawpick command, so a team can rerun any of them alone):
#   1. synthesise the training set (seed SEED) and a held-out set from another seed
#   2. train the detector (STEPS darknet iterations of BATCH images at SIZE px)
#   3. AP@0.5 per class on the held-out set
#   4. train the descriptor on the training set's re-ID crops
#   5. export both to ONNX (verified against torch), the detector also in fp16 with its AP change
#   6. the simulated picking evaluation with the exported model (and the oracle beside it)
#   7. copy the models, their metrics and the sim reports into models/zoo/
# Everything it measured is in OUT/zoo_summary.txt, the material of models/zoo/MODEL_CARD.md.
#
# Running time, from the per-step times measured on the shared 2-core machine (2 torch
# threads): detector ~0.8 s per 320 px training image at load 8 (13 s per 16-image step),
# ~0.56 s per 256 px image at load 3-5 (4.5 s per 8-image step); the berry descriptor ~0.08 s
# per 16 x 4 step on one thread; an idle machine is ~3.5x faster (the demo test: 20 s idle,
# 77 s at load 8). The defaults: detector 3000 x 16 images at 320 px ~ 11-12 h at load 4,
# ~3.5 h idle; descriptor 60 x 100 steps ~ 10 min; synthesis of 3000 +
# 400 images and 24 sequences ~15 min; evaluations, exports and 2 x 4 x 20 episodes ~15 min.
# STEPS, BATCH, SIZE and REID_STEPS scale it linearly (SIZE quadratically).
set -euo pipefail

cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SP="$PY -m strawpick.cli"
OUT=${OUT:-runs/zoo}
SEED=${SEED:-0}
IMAGES=${IMAGES:-3000}          # training images (4 frames per simulated scene)
SEQUENCES=${SEQUENCES:-24}      # MOT sequences: re-ID crops of the same berry over time
HELD_OUT=${HELD_OUT:-400}       # held-out images, from seed SEED + 1000 (other scenes)
STEPS=${STEPS:-3000}            # detector optimiser steps
BATCH=${BATCH:-16}
SIZE=${SIZE:-320}               # training, evaluation and export input (multiple of 32)
LR=${LR:-0.001}
REID_EPOCHS=${REID_EPOCHS:-60}
REID_STEPS=${REID_STEPS:-100}   # P x K batches (16 x 4 crops) per descriptor epoch
EPISODES=${EPISODES:-20}        # per method and perception, smoke suite
THREADS=${THREADS:-2}
ZOO=${ZOO:-models/zoo}
export OMP_NUM_THREADS=$THREADS MUJOCO_GL=${MUJOCO_GL:-egl}

if [ -e "$OUT" ] && [ -n "$(ls -A "$OUT")" ]; then
    echo "$OUT exists and is not empty; set OUT to a new folder" >&2
    exit 1
fi
mkdir -p "$OUT"
t0=$(date +%s)
stamp() { echo "[$(( $(date +%s) - t0 )) s] $*" | tee -a "$OUT/zoo_summary.txt"; }

stamp "1. synthesise: $IMAGES training images (seed $SEED), $HELD_OUT held-out (seed $((SEED + 1000)))"
$SP data synth --out "$OUT/data" --images "$IMAGES" --sequences "$SEQUENCES" --seed "$SEED"
$SP data synth --out "$OUT/heldout" --images "$HELD_OUT" --sequences 0 --no-reid \
    --seed $((SEED + 1000))
# 5% of the training images (not scenes) to watch training every 500 steps; the model card's
# figures come from the held-out set of other scenes
$SP data split "$OUT/data/detection/yolo" --valid-fraction 0.05 --seed "$SEED" --overwrite

stamp "2. train the detector: $STEPS steps x $BATCH images at $SIZE px"
cat > "$OUT/train_detector.yaml" <<EOF
batch: $BATCH
subdivisions: 1
width: $SIZE
height: $SIZE
learning_rate: $LR
burn_in: $(( STEPS / 10 ))
policy: cosine
multiscale: false
workers: 1
eval_every: 500
EOF
# `train detector --cfg` takes a file path: the bundled cfg's
CFG=$($PY -c "from strawpick.models.zoo import cfg_path; print(cfg_path('yolov4-tiny-strawberry'))")
$SP train detector --cfg "$CFG" --data "$OUT/data/detection/yolo" \
    --config "$OUT/train_detector.yaml" --max-batches "$STEPS" --seed "$SEED" --out "$OUT/detector"

stamp "3. AP@0.5 on the held-out set"
$PY - "$OUT" "$SIZE" <<'EOF' | tee -a "$OUT/zoo_summary.txt"
import sys
from pathlib import Path
from strawpick.models.zoo import cfg_path
from strawpick.train.config import EvalConfig
from strawpick.train.evaluate import eval_detector
out, size = Path(sys.argv[1]), int(sys.argv[2])
result, _ = eval_detector(EvalConfig(
    cfg=cfg_path("yolov4-tiny-strawberry"), weights=out / "detector" / "last.pt",
    data=out / "heldout" / "detection" / "yolo", out=out / "heldout_eval", split="all",
    width=size, height=size))
for name, ap in zip(result.class_names, result.ap50):
    print(f"held-out AP@0.5 {name}: {100 * ap:.2f} %")
print(f"held-out mAP@0.5 {100 * result.map50:.2f} %, mAP@0.5:0.95 {100 * result.map50_95:.2f} %")
EOF

stamp "4. train the berry descriptor: $REID_EPOCHS epochs of $REID_STEPS steps"
# the shipped architecture (docs/tracking.md, "A descriptor for the robot")
cat > "$OUT/train_reid.yaml" <<EOF
steps_per_epoch: $REID_STEPS
kappa_init: 10.0
descriptor:
  width: 8
  activation: relu
EOF
$SP train reid --data "$OUT/data/reid" --config "$OUT/train_reid.yaml" --out "$OUT/descriptor" \
    --epochs "$REID_EPOCHS" --p 16 --k 4 --input-size 32 32 --seed "$SEED" \
    | tee -a "$OUT/zoo_summary.txt"

stamp "5. export (fp32 and fp16 detector, descriptor), verified against torch"
mkdir -p "$OUT/export"
$SP export onnx detector --weights "$OUT/detector/last.pt" --size "${SIZE}x${SIZE}" \
    --images "$OUT/heldout/detection/yolo/images" --model-version "zoo-seed$SEED" \
    --out "$OUT/export/yolov4-tiny-strawberry.onnx" | tee -a "$OUT/zoo_summary.txt"
$SP export onnx detector --weights "$OUT/detector/last.pt" --size "${SIZE}x${SIZE}" \
    --images "$OUT/heldout/detection/yolo/images" --model-version "zoo-seed$SEED" \
    --precision fp16 --labels "$OUT/heldout/detection/yolo" \
    --out "$OUT/export/yolov4-tiny-strawberry.fp16.onnx" | tee -a "$OUT/zoo_summary.txt"
$SP export onnx descriptor --weights "$OUT/descriptor/best.pt" --model-version "zoo-seed$SEED" \
    --images "$OUT/heldout/detection/yolo/images" --out "$OUT/export/descriptor-32x32.onnx" \
    | tee -a "$OUT/zoo_summary.txt"

stamp "6. simulated picking: smoke suite, $EPISODES episodes, model and oracle perception"
$PY - "$OUT" <<'EOF'
import sys
from pathlib import Path
from strawpick.runtime.calibration import save_extrinsic
from strawpick.sim_eval.rig import CameraConfig
save_extrinsic(CameraConfig().camera_to_arm, Path(sys.argv[1]) / "export" / "sim_calibration.yaml")
EOF
$SP export bundle --detector "$OUT/export/yolov4-tiny-strawberry.onnx" \
    --descriptor "$OUT/export/descriptor-32x32.onnx" \
    --calibration "$OUT/export/sim_calibration.yaml" \
    --out "$OUT/bundle"
for p in model oracle; do
    $SP sim eval --suite smoke --methods direct,look_once,hybrid,hybrid_plus --perception "$p" \
        --model "$OUT/bundle" --episodes "$EPISODES" --workers "$THREADS" --out "$OUT/sim_$p" \
        --quiet
done

stamp "7. copy into $ZOO"
mkdir -p "$ZOO"
cp "$OUT/export/yolov4-tiny-strawberry.fp16.onnx" "$OUT/export/descriptor-32x32.onnx" "$ZOO/"
cp "$OUT/detector/last.weights" "$ZOO/yolov4-tiny-strawberry.weights"
cp "$OUT/heldout_eval/metrics.json" "$ZOO/heldout_metrics.json"
cp "$OUT/sim_model/report.md" "$ZOO/sim_model_report.md"
cp "$OUT/sim_oracle/report.md" "$ZOO/sim_oracle_report.md"
ls -l "$ZOO" | tee -a "$OUT/zoo_summary.txt"
stamp "done: fill models/zoo/MODEL_CARD.md from $OUT/zoo_summary.txt"
