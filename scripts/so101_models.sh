#!/usr/bin/env bash
# The learned side on a real robot: the SO-101 (example-robot-data, 6 DoF, gravity) under the
# tracking policy. Simulates the training sets (2000 trajectories for the DPF, 4000 for the
# HNN, from the same seed), trains the HNN and the DPF with the cpu preset,
# and evaluates the DPF (unguided) with the hold, constant-velocity and reference rows and the
# HNN rollout over three fresh test seeds (one test set of 16 tracking trajectories each).
#
#     bash scripts/so101_models.sh [FOLDER]     (default: so101-run; each step skips what exists)
#
# Needs the robots extra (pip install 'hamcheck[robots]'). docs/results-so101.md gives each
# step's time on a 2-core CPU machine (the HNN's training is the longest: 78 min).
set -euo pipefail
dir=${1:-so101-run}
mkdir -p "$dir"
cd "$dir"
arm=example-robot-data:so101
[ -f train.h5 ] || hamcheck simulate --arm $arm --policy tracking --n 2000 --length 1000 \
    --seed 0 --out train.h5
[ -f train4000.h5 ] || hamcheck simulate --arm $arm --policy tracking --n 4000 --length 1000 \
    --seed 0 --out train4000.h5
[ -f hnn.pt ] || OMP_NUM_THREADS=1 hamcheck train hnn --data train4000.h5 --out hnn.pt \
    --preset cpu --seed 0 --epochs 150 --kinetic quadratic --features trig
[ -f dpf.pt ] || hamcheck train dpf --data train.h5 --out dpf.pt --preset cpu --seed 0
[ -f eval/results.json ] || hamcheck eval --generator dpf --checkpoint dpf.pt --hnn hnn.pt \
    --guidance none --policies tracking --seeds 1,2,3 --n 16 --out eval --quiet
