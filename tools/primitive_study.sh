#!/bin/bash
# The movement-primitive route (issue 24, README "Results"): PPO on DualArmCarryPrimitive-v0 (one
# decision per carry: the primitive's duration and time law), five seeds at the same budget, two
# trainings side by side (one core each); every checkpoint of every seed on the benchmark's 100
# held-out episodes (the train-fast table: tools/primitive_train_fast.py), and the final models
# beside the Cartesian quintic and its x0.8 variant, with seed statistics. From a clone's root;
# results go to $OUT (default out/primitive; OUT=results/primitive refreshes the committed ones).
#   bash tools/primitive_study.sh
set -euo pipefail
OUT=${OUT:-out/primitive}
RUNS=${RUNS:-runs/primitive}
SEEDS=${SEEDS:-"0 1 2 3 4"}
export MUJOCO_GL=${MUJOCO_GL:-egl}

train() {
  [ -f "$RUNS/prim_s$1/model.zip" ] || dualarm-train --algo ppo --config ppo_primitive \
    --env-id DualArmCarryPrimitive-v0 --seed "$1" --eval-freq 500 --checkpoint-freq 500 \
    --run-dir "$RUNS" --run-name "prim_s$1" --no-progress > "$RUNS/prim_s$1.log" 2>&1
}
mkdir -p "$RUNS"
set -- $SEEDS
while [ $# -gt 0 ]; do  # two at a time
  train "$1" & a=$!
  if [ $# -gt 1 ]; then train "$2" & b=$!; wait "$b"; fi
  wait "$a"
  shift $(( $# > 1 ? 2 : 1 ))
done
for s in $SEEDS; do
  ckpts=$(ls "$RUNS/prim_s$s/checkpoints/"model_*_steps.zip | sort -t_ -k2 -n | paste -sd, -)
  dualarm-benchmark --policies "$ckpts" --episodes 100 --workers 2 --no-plots --out "$OUT/checkpoints_s$s"
done
python tools/primitive_train_fast.py --runs "$RUNS" --checkpoints "$OUT" --seeds $SEEDS > "$OUT/train_fast.md"
policies=cartesian,cartesian@x0.8$(for s in $SEEDS; do printf ",%s" "$RUNS/prim_s$s"; done)
dualarm-benchmark --policies "$policies" --episodes 100 --workers 2 --out "$OUT/benchmark"
dualarm-seeds "$OUT/benchmark/episodes.csv" --out "$OUT/seeds"
