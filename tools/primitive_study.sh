#!/bin/bash
# The movement-primitive route (issue 24, README "Results"): PPO on DualArmCarryPrimitive-v0 (one
# decision per carry: the primitive's duration and time law) at the same budget, two trainings
# side by side (one core each): ten seeds of the shipped config (ppo_primitive: time_weight 0.6,
# $SEEDS) and five of its ablation with the env's default time_weight 0.3 (prim_tw03_s*,
# $ABLATION_SEEDS); every checkpoint of the shipped config's seeds on the benchmark's 100 held-out
# episodes (the train-fast table: tools/primitive_train_fast.py; a seed whose checkpoints are
# already in $OUT is not run again), and the final models of both beside the Cartesian quintic
# and its x0.8 variant, with seed statistics. From a clone's root; results go to $OUT (default
# out/primitive; OUT=results/primitive refreshes the committed ones).
#   bash tools/primitive_study.sh            # train (skips finished runs), then evaluate
#   bash tools/primitive_study.sh evaluate   # evaluate only
set -euo pipefail
OUT=${OUT:-out/primitive}
RUNS=${RUNS:-runs/primitive}
SEEDS=${SEEDS:-"0 1 2 3 4 5 6 7 8 9"}
ABLATION_SEEDS=${ABLATION_SEEDS:-"0 1 2 3 4"}
export MUJOCO_GL=${MUJOCO_GL:-egl}

train() {  # name seed [dualarm-train arguments]
  local name=$1 seed=$2
  shift 2
  [ -f "$RUNS/${name}_s$seed/model.zip" ] || dualarm-train --algo ppo --config ppo_primitive \
    --env-id DualArmCarryPrimitive-v0 --seed "$seed" --eval-freq 500 --checkpoint-freq 500 \
    --run-dir "$RUNS" --run-name "${name}_s$seed" --no-progress "$@" > "$RUNS/${name}_s$seed.log" 2>&1
}
mkdir -p "$RUNS" "$OUT"
if [ "${1:-}" != evaluate ]; then
  jobs=()  # the runs not finished yet, paired in this order
  for s in $SEEDS; do
    [ -f "$RUNS/prim_s$s/model.zip" ] || jobs+=("prim $s")
    if [[ " $ABLATION_SEEDS " == *" $s "* ]] && [ ! -f "$RUNS/prim_tw03_s$s/model.zip" ]; then
      jobs+=("prim_tw03 $s --env-arg time_weight=0.3")
    fi
  done
  for ((i = 0; i < ${#jobs[@]}; i += 2)); do  # two at a time
    train ${jobs[i]} & a=$!
    if ((i + 1 < ${#jobs[@]})); then train ${jobs[i + 1]} & b=$!; wait "$b"; fi
    wait "$a"
  done
fi
for s in $SEEDS; do
  [ -f "$OUT/checkpoints_s$s/episodes.csv" ] && continue
  ckpts=$(ls "$RUNS/prim_s$s/checkpoints/"model_*_steps.zip | sort -t_ -k2 -n | paste -sd, -)
  dualarm-benchmark --policies "$ckpts" --episodes 100 --workers 2 --no-plots --out "$OUT/checkpoints_s$s"
done
python tools/primitive_train_fast.py --runs "$RUNS" --checkpoints "$OUT" --seeds $SEEDS > "$OUT/train_fast.md"
policies=cartesian,cartesian@x0.8$(for s in $SEEDS; do printf ",%s" "$RUNS/prim_s$s"; done)
policies+=$(for s in $ABLATION_SEEDS; do printf ",%s" "$RUNS/prim_tw03_s$s"; done)
dualarm-benchmark --policies "$policies" --episodes 100 --workers 2 --out "$OUT/benchmark"
dualarm-seeds "$OUT/benchmark/episodes.csv" --out "$OUT/seeds"
