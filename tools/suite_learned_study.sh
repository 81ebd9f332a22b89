#!/bin/bash
# The learned routes on the task suite (issue 25, README "Task suite", results/suite_learned/):
# three seeds per route and task at the same budget, two trainings at a time (one core each), then
# each task's 100 held-out benchmark episodes (seeds 1 000 000 + i) of the task's runs.
# * residual route, `--config sac_residual_smooth2_b09` (50k SAC steps): on the Cartesian quintic
#   for the hard, heavy and disturbance tasks, on the via-point planner (the config's entries) for
#   the moving-goal and obstacle tasks; runs b09_<task>_s<seed> in $RES_RUNS.
# * movement primitive, `--config ppo_primitive` on DualArmCarryPrimitive-v0 with carry_id=<task>
#   and t_max=4.0 (6 000 decisions): every task, with detour=true on the obstacle task and
#   follow_goal=true on the moving-goal task, and on these two the long carries' reward
#   (jerk_log=true, failure_reward=-5); runs prim_<task>_s<seed> in $PRIM_RUNS.
# From a clone's root; results go to $OUT (default out/suite_learned; OUT=results/suite_learned
# refreshes the committed ones): $OUT/<task id>/ (residual) and $OUT/<task id>/primitive/.
#   bash tools/suite_learned_study.sh            # train (skips finished runs), then evaluate
#   bash tools/suite_learned_study.sh evaluate   # evaluate only
#   RESIDUAL_TASKS="moving obstacle" PRIMITIVE_TASKS=waypoints bash tools/suite_learned_study.sh   # some tasks
set -euo pipefail
OUT=${OUT:-out/suite_learned}
RES_RUNS=${RES_RUNS:-runs/suite_residual}
PRIM_RUNS=${PRIM_RUNS:-runs/suite_primitive}
SEEDS=${SEEDS:-"0 1 2"}
export MUJOCO_GL=${MUJOCO_GL:-egl}
declare -A ID=([hard]=DualArmCarryHard-v0 [heavy]=DualArmCarryHeavy-v0 [disturbance]=DualArmCarryDisturbance-v0
  [moving]=DualArmCarryMovingGoal-v0 [obstacle]=DualArmCarryObstacle-v0 [waypoints]=DualArmCarryWaypoints-v0)
RESIDUAL_TASKS=${RESIDUAL_TASKS:-"hard heavy disturbance moving obstacle"}
PRIMITIVE_TASKS=${PRIMITIVE_TASKS:-"hard heavy disturbance waypoints moving obstacle"}
LONG="--env-arg jerk_log=true --env-arg failure_reward=-5"  # long carries: the primitive env's docstring
declare -A PRIM_ARGS=([obstacle]="--env-arg detour=true $LONG" [moving]="--env-arg follow_goal=true $LONG")

residual() {  # task seed
  local run="$RES_RUNS/b09_$1_s$2"
  [ -f "$run/model.zip" ] || dualarm-train --algo sac --config sac_residual_smooth2_b09 --env-id "${ID[$1]}" \
    --seed "$2" --run-dir "$RES_RUNS" --run-name "b09_$1_s$2" --no-progress > "$run.log" 2>&1
}
primitive() {  # task seed
  local run="$PRIM_RUNS/prim_$1_s$2"
  [ -f "$run/model.zip" ] || dualarm-train --algo ppo --config ppo_primitive --env-id DualArmCarryPrimitive-v0 \
    --seed "$2" --eval-freq 500 --checkpoint-freq 500 --run-dir "$PRIM_RUNS" --run-name "prim_$1_s$2" \
    --no-progress --env-arg "carry_id=${ID[$1]}" --env-arg t_max=4.0 ${PRIM_ARGS[$1]:-} > "$run.log" 2>&1
}
mkdir -p "$RES_RUNS" "$PRIM_RUNS" "$OUT"
if [ "${1:-}" != evaluate ]; then
  jobs=()
  for t in $RESIDUAL_TASKS; do for s in $SEEDS; do jobs+=("residual $t $s"); done; done
  for t in $PRIMITIVE_TASKS; do for s in $SEEDS; do jobs+=("primitive $t $s"); done; done
  for ((i = 0; i < ${#jobs[@]}; i += 2)); do  # two at a time
    ${jobs[i]} & a=$!
    if ((i + 1 < ${#jobs[@]})); then ${jobs[i + 1]} & b=$!; wait "$b"; fi
    wait "$a"
  done
fi
for t in $RESIDUAL_TASKS; do
  dualarm-benchmark --task "${ID[$t]}" --episodes 100 --workers 2 --out "$OUT/${ID[$t]}" \
    --policies "$(for s in $SEEDS; do printf "%s," "$RES_RUNS/b09_${t}_s$s"; done | sed 's/,$//')"
done
for t in $PRIMITIVE_TASKS; do
  dualarm-benchmark --task "${ID[$t]}" --episodes 100 --workers 2 --out "$OUT/${ID[$t]}/primitive" \
    --policies "$(for s in $SEEDS; do printf "%s," "$PRIM_RUNS/prim_${t}_s$s"; done | sed 's/,$//')"
done
