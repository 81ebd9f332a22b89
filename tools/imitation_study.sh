#!/bin/bash
# The imitation baseline (README "Results", from demonstrations): record the Cartesian planner's
# demonstrations on seeds 2 000 000+ (apart from the benchmark's held-out 1 000 000+), clean and
# with DART-style action noise, fit behaviour cloning on each with three seeds (and an action-
# chunking policy, 10 steps, on the noisy ones), evaluate every
# run on the benchmark's 100 held-out episodes and aggregate over seeds. From a clone's root;
# results go to $OUT (default out/imitation; OUT=results/imitation refreshes the committed ones).
# Then ACT's ensemble weight k on seed 0 (k = 0, 0.1, 0.3 beside the study's 0.01: the same fit,
# bitwise, since k only weighs the overlapping chunks at execution) into $OUT/ensemble_k, with each
# fit's pairs and wall time (fits.md).
#   bash tools/imitation_study.sh            # everything
#   bash tools/imitation_study.sh ensemble   # the demonstrations, seed 0's chunked fits and the k sweep only
set -euo pipefail
OUT=${OUT:-out/imitation}
RUNS=${RUNS:-runs/imitation}
EPISODES=${EPISODES:-200}
export MUJOCO_GL=${MUJOCO_GL:-egl}

NOISES=$([ "${1:-}" = ensemble ] && echo 0.3 || echo 0 0.3)
for noise in $NOISES; do
  name=$([ "$noise" = 0 ] && echo clean || echo dart)
  demos="$RUNS/demos_$name"
  [ -f "$demos/demos.json" ] || dualarm-demos --policy cartesian --episodes "$EPISODES" --action-noise "$noise" \
    --formats minari --out "$demos" --no-progress
  [ "${1:-}" = ensemble ] && continue
  for s in 0 1 2; do
    run="$RUNS/bc_${name}_s$s"
    [ -f "$run/model.zip" ] || dualarm-imitate --dataset "$demos/minari/dualarm/default-cartesian-v0" --seed "$s" \
      --epochs 50 --out "$run"
  done
done
act10() {  # seed k run
  [ -f "$3/model.zip" ] || dualarm-imitate --dataset "$RUNS/demos_dart/minari/dualarm/default-cartesian-v0" \
    --seed "$1" --epochs 50 --chunk 10 --ensemble-k "$2" --out "$3"
}
if [ "${1:-}" != ensemble ]; then
  # action chunking with temporal ensembling (ACT's execution), on the DART demonstrations
  for s in 0 1 2; do act10 "$s" 0.01 "$RUNS/act10_dart_s$s"; done
  policies=cartesian$(for name in bc_clean bc_dart act10_dart; do for s in 0 1 2; do printf ",%s" "$RUNS/${name}_s$s"; done; done)
  dualarm-benchmark --policies "$policies" --episodes 100 --workers 2 --out "$OUT/benchmark"
  dualarm-seeds "$OUT/benchmark/episodes.csv" --out "$OUT/seeds"
fi
act10 0 0.01 "$RUNS/act10_dart_s0"
for k in 0 0.1 0.3; do act10 0 "$k" "$RUNS/act10_dart_s0_k$k"; done
runs="$RUNS/act10_dart_s0_k0 $RUNS/act10_dart_s0 $RUNS/act10_dart_s0_k0.1 $RUNS/act10_dart_s0_k0.3"
dualarm-benchmark --policies "$(echo $runs | tr ' ' ,)" --episodes 100 --workers 2 --out "$OUT/ensemble_k"
python - "$OUT/ensemble_k/fits.md" $runs <<'PY'
import sys, yaml
from pathlib import Path
rows = ["# The chunked fits of the ensemble-weight sweep (tools/imitation_study.sh, from each run's config.yaml)", "",
        "| run | ensemble k | demonstration pairs | epochs | final MSE | fit wall time [s] |", "|---|---|---|---|---|---|"]
for run in sys.argv[2:]:
    c = yaml.safe_load(Path(run, "config.yaml").read_text())
    rows.append(f"| {Path(run).name} | {c['chunk']['ensemble_k']} | {c['pairs']} | {c['bc']['epochs']} | {c['final_mse']:.6g} | {c['wall_time_s']} |")
out = Path(sys.argv[1])
tmp = out.with_name(out.name + ".tmp")
tmp.write_text("\n".join(rows) + "\n")
tmp.replace(out)  # atomic: a stopped run leaves the old file whole
PY
