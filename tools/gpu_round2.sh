#!/usr/bin/env bash
# Round 2 on one GPU: (1) re-evaluate checkpoints/rpo_full_mdp.pt on the GPU (seeds 1, 2; graph and eager
# step) to compare with the CPU evaluation; (2) train three variants concurrently (500 iterations, 4096
# envs) and evaluate each on 100 held-out trials (seed 1). Writes <= 8 files to OUT.
set -uo pipefail
out=${1:?usage: gpu_round2.sh OUT}; logs=/tmp/uav_logs2; mkdir -p "$out" "$logs"
python - "$out/diag.json" <<'PY'
import json, sys
from tools.play import evaluate
from uav_warp.world import SimCfg
res = {}
for name, seed, ov in (("graph_seed1", 1, None), ("graph_seed2", 2, None), ("eager_seed1", 1, {"sim": SimCfg(use_cuda_graph=False)})):
    r = evaluate("checkpoints/rpo_full_mdp.pt", ["mdp"], 100, seed, "cuda:0", env_overrides=ov)["scenarios"]["mdp"]
    res[name] = r
    print(name, r["successes"], r["crash_rate"], flush=True)
json.dump(res, open(sys.argv[1], "w"), indent=1)
PY
run() {  # name algo extra-args...
  local name=$1 algo=$2; shift 2
  python tools/train.py --num_envs 4096 --algo "$algo" --scenario mdp --max_iterations 500 --seed 0 \
    --log_dir "$logs/$name" "$@" > "$logs/$name.log" 2>&1
  python tools/play.py --checkpoint "$logs/$name/policy_small.pt" --scenarios mdp --trials 100 --seed 1 \
    --device cuda:0 --out "$logs/$name/play" > "$logs/$name.play.log" 2>&1
}
run rpo_g995 rpo_full --agent algorithm.gamma=0.995 &
run rpo_g998 rpo_full --agent algorithm.gamma=0.998 &
run ppo_g995 ppo --agent algorithm.gamma=0.995 &
wait
python - "$logs" "$out/round2.json" <<'PY'
import json, os, sys
logs, dst = sys.argv[1:]
res = {}
for name in ("rpo_g995", "rpo_g998", "ppo_g995"):
    d = {}
    for key, f in (("summary", f"{name}/summary.json"), ("play", f"{name}/play/play.json")):
        p = os.path.join(logs, f)
        d[key] = json.load(open(p)) if os.path.exists(p) else None
    res[name] = d
    pl = d["play"]["scenarios"]["mdp"] if d["play"] else {}
    print(name, "success", pl.get("successes"), "crash", pl.get("crash_rate"), "train_s", (d["summary"] or {}).get("wall_time_s"))
json.dump(res, open(dst, "w"), indent=1)
PY
for name in rpo_g995 rpo_g998 ppo_g995; do
  cp "$logs/$name/policy_small.pt" "$out/${name}.pt" 2>/dev/null
  tail -3 "$logs/$name.log"
done
cp "$(ls $logs/rpo_g995/events.out.tfevents.* | head -1)" "$out/rpo_g995.tfevents" 2>/dev/null
cp "$(ls $logs/rpo_g998/events.out.tfevents.* | head -1)" "$out/rpo_g998.tfevents" 2>/dev/null
ls -la "$out"
