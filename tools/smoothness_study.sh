#!/bin/bash
# The smoothness study (docs/details.md, "Smoothness routes"): train every route over seeds with
# the same budget, evaluate every run on the benchmark's 100 held-out episodes, aggregate over
# seeds, draw the time-jerk frontier. From a clone's root; results go to $OUT (default
# out/smoothness; results/smoothness refreshes the committed ones).
#   bash tools/smoothness_study.sh train     # the trainings (hours on 2 cores; skips finished runs)
#   bash tools/smoothness_study.sh evaluate  # benchmark, seed statistics, frontier, train-fast table
set -euo pipefail
RUNS=${RUNS:-runs/seeds}
OUT=${OUT:-out/smoothness}
export MUJOCO_GL=${MUJOCO_GL:-egl}

train() {  # config seed...: 50k steps each, evaluated every 5k steps on 10 episodes; ALGO (sac) and STEPS override
  local cfg=$1; shift
  local steps=${STEPS:-50000} freq=5000
  [ "$steps" -gt 50000 ] && freq=10000
  for s in "$@"; do
    local name="${cfg}_$((steps / 1000))k_s$s"
    [ -f "$RUNS/$name/model.zip" ] && continue
    dualarm-train --algo "${ALGO:-sac}" --config "$cfg" --seed "$s" --total-timesteps "$steps" --eval-freq "$freq" \
      --eval-episodes 10 --run-dir "$RUNS" --run-name "$name" --no-progress
  done
}

case "${1:-}" in
train)
  for cfg in sac_residual_smooth2_b09 sac_residual_smooth2 sac_residual_smooth sac_residual sac_residual_sde sac_residual_pink \
    sac_nosmooth sac_lowpass; do
    train "$cfg" 0 1 2 3 4
  done
  ALGO=caps train caps_residual 0 1 2 3 4
  # the from-scratch low-pass at the shipped sac_master_lowpass's budget; that policy is its seed 0
  # (copy dualarm_env/assets/policies/sac_master_lowpass to $RUNS/sac_lowpass_150k_s0, eval_log.csv
  # as eval/log.csv, instead of training it again)
  STEPS=150000 train sac_lowpass 0 1 2 3 4
  ;;
evaluate)
  runs() { ls -d "$RUNS"/"$1"_"${2:-50k}"_s* | while read -r d; do if [ -s "$d/model.zip" ]; then echo "$d"; fi; done; }
  # the same filter bolted onto the policies trained without it: the env's one-stage low-pass
  # (and the residual's smaller scale) under sac_nosmooth and sac_residual policies
  views=()
  for d in $(runs sac_nosmooth); do
    v="$RUNS/views/sac_nosmooth_boltlp_50k_s${d##*_s}"
    python tools/with_env_args.py "$d" "$v" action_smoothing=0.8 >/dev/null
    views+=("$v")
  done
  for d in $(runs sac_residual); do
    v="$RUNS/views/sac_residual_boltlp01_50k_s${d##*_s}"
    python tools/with_env_args.py "$d" "$v" action_smoothing=0.8 residual_scale=0.1 >/dev/null
    views+=("$v")
  done
  learned=$(printf '%s,' $(runs caps_residual) $(runs sac_residual_smooth2_b09) $(runs sac_residual_smooth2) $(runs sac_residual_smooth) \
    $(runs sac_residual) $(runs sac_residual_sde) $(runs sac_residual_pink) $(runs sac_lowpass 150k) $(runs sac_lowpass) $(runs sac_nosmooth) "${views[@]}")
  dualarm-benchmark --policies "joint,cartesian,cartesian@x0.8,sac_master_lowpass,${learned%,}" \
    --episodes 100 --workers 2 --out "$OUT/benchmark"
  dualarm-seeds "$OUT/benchmark/episodes.csv" --out "$OUT/seeds" --min-seeds 5 --exclude sac_master_lowpass
  # the frontier: the shipped policies (b09 is its config's seed 4, smooth2 seed 0, sac_master_lowpass
  # sac_lowpass at 150k steps, seed 0) and the first seed of the other routes
  first() { runs "$1" | head -1; }
  dualarm-benchmark --policies "joint,cartesian,cartesian@x0.8,sac_residual_smooth2_b09,sac_residual_smooth2,$(first sac_residual_smooth),$(first sac_residual),sac_master_lowpass" \
    --episodes 100 --workers 2 --frontier --out "$OUT/frontier"
  python tools/train_fast.py $(runs caps_residual) $(runs sac_residual_smooth2_b09) $(runs sac_residual_smooth2) $(runs sac_residual_smooth) $(runs sac_residual) \
    $(runs sac_residual_sde) $(runs sac_residual_pink) \
    $(runs sac_lowpass 150k) $(runs sac_lowpass) $(runs sac_nosmooth) \
    --out "$OUT/train_fast.md" --conditions "${CONDITIONS:-}"
  ;;
*)
  echo "usage: $0 train|evaluate" >&2
  exit 2
  ;;
esac
