#!/usr/bin/env bash
# Issue-3 learning proof on one GPU: train rpo_full and ppo on mdp (4096 envs, 500 iterations), then
# evaluate both on 100 held-out trials. Copies the small checkpoints, summaries, play results and
# TensorBoard event files to OUT (flat; at most 8 files).
#   usage: bash tools/gpu_train_mdp.sh OUT [ALGO ...]       (default algos: rpo_full ppo)
set -euo pipefail
out=${1:?usage: gpu_train_mdp.sh OUT [ALGO ...]}; shift || true
algos=("$@"); [ ${#algos[@]} -gt 0 ] || algos=(rpo_full ppo)
mkdir -p "$out"; logs=${LOGS:-/tmp/uav_logs}
for algo in "${algos[@]}"; do
  python tools/train.py --num_envs 4096 --algo "$algo" --scenario mdp --max_iterations 500 --seed 0 \
    --log_dir "$logs/$algo" 2>&1 | grep -E "^\[train\]|Learning iteration (0|99|199|299|399|499)/" || true
  cp "$logs/$algo/policy_small.pt" "$out/${algo}_mdp.pt"
  cp "$logs/$algo/summary.json" "$out/${algo}_mdp_summary.json"
  cp "$(ls "$logs/$algo"/events.out.tfevents.* | head -1)" "$out/${algo}_mdp.tfevents"
  python tools/play.py --checkpoint "$out/${algo}_mdp.pt" --scenarios mdp --trials 100 --seed 1 \
    --out "$logs/$algo/play"
  cp "$logs/$algo/play/play.json" "$out/${algo}_mdp_play.json"
done
