#!/usr/bin/env bash
# GPU round 2 (owed): rpo_full on mdp with a longer discount horizon, one variant after the other
# (three concurrent runs did not fit in one 540 s call), each evaluated on 100 held-out trials (seed 1)
# and copied to OUT as soon as it finishes. <= 8 files: <name>.pt, <name>_summary.json, <name>_play.json.
#   usage: bash tools/gpu_round2.sh OUT [NAME=GAMMA ...]      (default: rpo_g995=0.995 rpo_g998=0.998)
set -uo pipefail
out=${1:?usage: gpu_round2.sh OUT [NAME=GAMMA ...]}; shift || true
variants=("$@"); [ ${#variants[@]} -gt 0 ] || variants=(rpo_g995=0.995 rpo_g998=0.998)
logs=/tmp/uav_logs2; mkdir -p "$out" "$logs"
for v in "${variants[@]}"; do
  name=${v%%=*}; gamma=${v#*=}
  python tools/train.py --num_envs 4096 --algo rpo_full --scenario mdp --max_iterations 500 --seed 0 \
    --agent algorithm.gamma="$gamma" --log_dir "$logs/$name" 2>&1 | grep "^\[train\]"
  cp "$logs/$name/policy_small.pt" "$out/$name.pt"
  cp "$logs/$name/summary.json" "$out/${name}_summary.json"
  python tools/play.py --checkpoint "$out/$name.pt" --scenarios mdp --trials 100 --seed 1 --device cuda:0 \
    --out "$logs/$name/play" 2>&1 | grep "^| mdp"
  cp "$logs/$name/play/play.json" "$out/${name}_play.json"
done
