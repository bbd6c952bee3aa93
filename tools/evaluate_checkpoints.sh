#!/usr/bin/env bash
# Regenerate the results tables from the committed checkpoints (CPU or GPU): evaluate every
# checkpoints/<algo>_<scenario>.pt on its scenario, the Lee-EKF baseline in both modes on the ten
# reference rows, then assemble docs-style tables.
#   bash tools/evaluate_checkpoints.sh                 # OUT=results/tables_run TRIALS=100 EVAL_SEED=1 DEVICE=auto
#   LEE=0 bash tools/evaluate_checkpoints.sh           # reuse results/lee_ekf_{naive,gated}/play.json
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-results/tables_run}; TRIALS=${TRIALS:-100}; EVAL_SEED=${EVAL_SEED:-1}; DEVICE=${DEVICE:-auto}; LEE=${LEE:-1}
declare -A files
for ckpt in checkpoints/*.pt; do
  name=$(basename "$ckpt" .pt)
  algo=""
  for a in rpo_critic rpo_lstm rpo_full rpo ppo; do [[ $name == ${a}_* ]] && { algo=$a; break; }; done
  [ -n "$algo" ] || { echo "skip $ckpt (name is not <algo>_<scenario>)"; continue; }
  scen=${name#"${algo}_"}
  python tools/play.py --checkpoint "$ckpt" --scenarios "$scen" --trials "$TRIALS" --seed "$EVAL_SEED" \
    --device "$DEVICE" --out "$OUT/$name"
  files[$algo]="${files[$algo]:-} $OUT/$name/play.json"
done
lee_dir=results
if [ "$LEE" = 1 ]; then
  lee_dir=$OUT
  for mode in naive gated; do
    python tools/play.py --controller "lee_ekf:$mode" --scenarios table2 --trials "$TRIALS" --seed "$EVAL_SEED" \
      --device "$DEVICE" --out "$OUT/lee_ekf_$mode"
  done
fi
args=()
for algo in "${!files[@]}"; do args+=("--$algo" ${files[$algo]}); done
python tools/tables.py "${args[@]}" --lee_ekf "$lee_dir/lee_ekf_naive/play.json" \
  --lee_ekf_gated "$lee_dir/lee_ekf_gated/play.json" --summaries docs/runs docs/runs/finetune --out "$OUT/tables"
