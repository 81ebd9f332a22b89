#!/bin/bash
# The imitation baseline (README "Results", from demonstrations): record the Cartesian planner's
# demonstrations on seeds 2 000 000+ (apart from the benchmark's held-out 1 000 000+), clean and
# with DART-style action noise, fit behaviour cloning on each with three seeds (and an action-
# chunking policy, 10 steps, on the noisy ones), evaluate every
# run on the benchmark's 100 held-out episodes and aggregate over seeds. From a clone's root;
# results go to $OUT (default out/imitation; OUT=results/imitation refreshes the committed ones).
#   bash tools/imitation_study.sh
set -euo pipefail
OUT=${OUT:-out/imitation}
RUNS=${RUNS:-runs/imitation}
EPISODES=${EPISODES:-200}
export MUJOCO_GL=${MUJOCO_GL:-egl}

for noise in 0 0.3; do
  name=$([ "$noise" = 0 ] && echo clean || echo dart)
  demos="$RUNS/demos_$name"
  [ -f "$demos/demos.json" ] || dualarm-demos --policy cartesian --episodes "$EPISODES" --action-noise "$noise" \
    --formats minari --out "$demos" --no-progress
  for s in 0 1 2; do
    run="$RUNS/bc_${name}_s$s"
    [ -f "$run/model.zip" ] || dualarm-imitate --dataset "$demos/minari/dualarm/default-cartesian-v0" --seed "$s" \
      --epochs 50 --out "$run"
  done
done
# action chunking with temporal ensembling (ACT's execution), on the DART demonstrations
for s in 0 1 2; do
  run="$RUNS/act10_dart_s$s"
  [ -f "$run/model.zip" ] || dualarm-imitate --dataset "$RUNS/demos_dart/minari/dualarm/default-cartesian-v0" \
    --seed "$s" --epochs 50 --chunk 10 --ensemble-k 0.01 --out "$run"
done
policies=cartesian$(for name in bc_clean bc_dart act10_dart; do for s in 0 1 2; do printf ",%s" "$RUNS/${name}_s$s"; done; done)
dualarm-benchmark --policies "$policies" --episodes 100 --workers 2 --out "$OUT/benchmark"
dualarm-seeds "$OUT/benchmark/episodes.csv" --out "$OUT/seeds"
