#!/usr/bin/env bash
# The GPU figures of docs/benchmarks.md and docs/reliability.md in one go, on one CUDA device:
#   1. the training-iteration profile of ppo and rpo_full at 4096 and 16384 envs, then each speed option at 4096;
#   2. determinism on CUDA: the same evaluation twice with the env step as a CUDA graph and twice eager, each also
#      with sim.deterministic_contacts and sim.deterministic_solver (hashes of play.json, trials.csv, ...; DET_MODES
#      picks among graph eager graph_det eager_det), and the same 3-iteration training twice (largest weight
#      difference); the model files of the trainings are deleted after the comparison;
#   2b. (detcost) the env step with the deterministic contact sort and solver against without, at 4096 and 65536 envs;
#   3. the MDP recipe end to end (4096 envs x 500 iterations) with validation every 20 iterations: env steps per
#      second and the training time to 98 of 100 validation landings, with the defaults and with E2E_AGENT;
#   3b. (robust) the committed robust policy's command (checkpoints/MANIFEST.json, ROBUST_ENTRY) on this device with
#      ROBUST_ENVS envs (default 4096), once per seed of ROBUST_SEEDS (default 0), one after the other; each run's
#      wall time, env steps and validation records, and its validation-chosen policy_best.pt, in robust.tar.gz;
#   4. the soak at 65536 envs (6 families x STEPS control steps; STEPS=2600 is ~1 B env steps), for SOAK_S seconds
#      or the time left, whichever is less (the soak shares its time among the families and reports the steps run).
#
#   bash tools/gpu_figures.sh OUT_DIR            # BUDGET_S (default 3000) bounds the whole run
#   PARTS="e2e determinism" bash tools/gpu_figures.sh OUT_DIR   # these parts, in this order
#   COMMIT=<sha> ...                              # the commit recorded in machine.txt (default: git HEAD of the copy)
#   DET_MODES, DET_TRIALS (100), DET_CAP_S (90 s per play), DET_TRAIN (1): the determinism part's plays;
#   OPTIONS (space-separated KEY=VALUE settings, one timed run each): the options part's list;
#   SOAK_S, SOAK_ARGS (e.g. --no_isolation_check): the soak's seconds and extra options;
#   E2E_RUNS ("default options"), E2E_EVAL_EVERY (20), E2E_ENVS, E2E_ITERS, E2E_AGENT: the end-to-end runs
#   ROBUST_ENTRY (rpo_full_robust), ROBUST_ENVS (4096), ROBUST_SEEDS ("0"), ROBUST_CAP_S (600 s per run): robust;
#   ROBUST_COMMAND: a uav-warp-train command line to run instead of the entry's train_command (same substitutions);
#   ROBUST_KEEP_LAST=1 keeps each run's latest model_<it>.pt; ROBUST_RESUME=DIR resumes DIR/s<seed> (an unpacked
#   robust.tar.gz's robust/ folder, carried in) for the rest of the command's iterations
#
# Results land in OUT_DIR (JSON, logs, hashes); progress.txt says what finished and when.
set -u
cd "$(dirname "$0")/.."
O=${1:?usage: tools/gpu_figures.sh OUT_DIR}
mkdir -p "$O"
BUDGET_S=${BUDGET_S:-3000}
STEPS=${STEPS:-2600}
DEV=${DEVICE:-cuda:0}
PARTS=${PARTS:-profile options determinism detcost e2e soak}
E2E_AGENT=${E2E_AGENT:-fused_optimizer=true algorithm.use_mixed_precision=true}
for part in $PARTS; do
  case "$part" in
    profile | options | determinism | detcost | e2e | robust | soak) ;;
    *) echo "tools/gpu_figures.sh: unknown part '$part' in PARTS (profile options determinism detcost e2e robust soak)" >&2
       exit 2 ;;
  esac
done
T0=$(date +%s)
el() { echo $(( $(date +%s) - T0 )); }
note() { echo "$* $(el)s" >> "$O/progress.txt"; }
# cap MAX_S [MIN_S]: the seconds a command may take, at most MAX_S and what BUDGET_S leaves (20 s kept for the
# summary); prints nothing and fails when under MIN_S (default 10) are left, so that the caller skips the command
cap() {
  local left=$(( BUDGET_S - $(el) - 20 ))
  [ "$left" -ge "${2:-10}" ] && echo $(( left < $1 ? left : $1 ))
}
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader
  echo "commit ${COMMIT:-$(git rev-parse HEAD 2>/dev/null) (git HEAD of this copy)}"
  python -c "import torch, warp, newton; print(torch.__version__, warp.__version__, newton.__version__)"; } \
  > "$O/machine.txt" 2>&1

part_profile() {
  local t
  t=$(cap 170) || { note "profile skipped"; return; }
  timeout "$t" python tools/benchmark.py --train --algos ppo,rpo_full --num_envs 4096,16384 --iterations 3 \
    --device "$DEV" --out "$O/train_profile.json" > "$O/log_profile.txt" 2>&1
  note "profile rc=$?"
}

part_options() {
  local i=0 opt t
  # OPTIONS: the --agent settings to time against the default (each a quoted list of KEY=VALUE);
  # recurrent_batches_once=false is rsl_rl's own mini-batch generator and padding, the before of the default
  local opts=("recurrent_batches_once=false" "fused_optimizer=true" "matmul_tf32=true" \
      "algorithm.use_mixed_precision=true" "torch_compile_mode=default" \
      "fused_optimizer=true matmul_tf32=true torch_compile_mode=default")
  [ -n "${OPTIONS:-}" ] && read -r -a opts <<< "$OPTIONS"
  for opt in "${opts[@]}"; do
    i=$((i + 1))
    t=$(cap 100) || { note "option$i skipped"; continue; }
    # shellcheck disable=SC2086  # opt is a list of KEY=VALUE arguments
    timeout "$t" python tools/benchmark.py --train --algos rpo_full,ppo --num_envs 4096 --iterations 3 \
      --device "$DEV" --agent $opt --out "$O/train_profile_option$i.json" >> "$O/log_profile.txt" 2>&1
    note "option$i ($opt) rc=$?"
  done
}

part_determinism() {
  local mode r extra t
  # DET_MODES: graph, eager, and the same with the deterministic contact sort and solver (graph_det, eager_det)
  for mode in ${DET_MODES:-graph eager graph_det eager_det}; do
    extra=()
    case "$mode" in
      graph) ;;
      eager) extra=(--env sim.use_cuda_graph=false) ;;
      graph_det) extra=(--env sim.deterministic_contacts=true sim.deterministic_solver=true) ;;
      eager_det) extra=(--env sim.use_cuda_graph=false sim.deterministic_contacts=true sim.deterministic_solver=true) ;;
      *) note "unknown determinism mode $mode"; continue ;;
    esac
    for r in 1 2; do
      t=$(cap "${DET_CAP_S:-90}") || { note "play $mode $r skipped"; continue; }
      timeout "$t" python tools/play.py --checkpoint checkpoints/rpo_full_mdp.pt --scenarios mdp,flicker_0.3 \
        --trials "${DET_TRIALS:-100}" --seed 1 --device "$DEV" --out "$O/determinism/${mode}_$r" --quiet "${extra[@]}" \
        >> "$O/log_determinism.txt" 2>&1
      note "play $mode $r rc=$?"
    done
  done
  (cd "$O/determinism" && sha256sum ./*/*) > "$O/determinism_hashes.txt" 2>&1
  [ "${DET_TRAIN:-1}" = 1 ] || return  # DET_TRAIN=0: the plays only
  for r in 1 2; do
    t=$(cap 90) || { note "train $r skipped"; continue; }
    timeout "$t" python tools/train.py --recipe paper --eval_every 0 --num_envs 4096 --max_iterations 3 --seed 0 \
      --device "$DEV" \
      --log_dir "$O/determinism/train_$r" > "$O/determinism/train_$r.log" 2>&1
    note "train $r rc=$?"
  done
  python - "$O/determinism" > "$O/determinism_training.txt" 2>&1 <<'PY'
import sys
from rl.checkpoint import read_checkpoint_file
d = sys.argv[1]
a, b = (read_checkpoint_file(f"{d}/train_{r}/model_2.pt") for r in (1, 2))
for k in ("actor_state_dict", "critic_state_dict"):
    print(k, "largest |difference|", max((a[k][n].float() - b[k][n].float()).abs().max().item() for n in a[k]))
PY
  rm -f "$O"/determinism/train_*/*.pt
}

part_e2e() {
  local run left agent
  for run in ${E2E_RUNS:-default options}; do
    agent=(); [ "$run" = options ] && read -r -a agent <<< "--agent $E2E_AGENT"
    left=$(cap "$BUDGET_S" 120) || { note "e2e $run skipped"; continue; }
    timeout "$left" python tools/train.py --recipe paper --num_envs "${E2E_ENVS:-4096}" --max_iterations "${E2E_ITERS:-500}" \
      --seed 0 --device "$DEV" \
      --log_dir "$O/e2e_$run" --eval_every "${E2E_EVAL_EVERY:-20}" --eval_scenarios mdp "${agent[@]}" > "$O/log_e2e_$run.txt" 2>&1
    note "e2e $run rc=$?"
    python - "$O/e2e_$run/summary.json" >> "$O/e2e.txt" 2>&1 <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
e = s.get("evaluation") or {}
print(sys.argv[1], "wall", s["wall_time_s"], "env steps/s", s["steps_per_s"], "first 98/100 at iteration",
      e.get("first_reached_iteration"), "train time", e.get("first_reached_train_time_s"))
PY
    rm -f "$O"/e2e_"$run"/model_*.pt
  done
}

part_robust() {
  local s t cmd d tag resume
  for s in ${ROBUST_SEEDS:-0}; do
    t=$(cap "${ROBUST_CAP_S:-600}" 120) || { note "robust s$s skipped"; continue; }
    d="$O/robust/s$s" tag=""
    mkdir -p "$O/robust"
    if [ -n "${ROBUST_RESUME:-}" ]; then  # continue the run in ROBUST_RESUME/s<seed> (from an earlier robust.tar.gz)
      [ -d "$ROBUST_RESUME/s$s" ] || { note "robust s$s: nothing to resume in $ROBUST_RESUME"; continue; }
      cp -r "$ROBUST_RESUME/s$s" "$d"
      tag=_resume
    fi
    # the manifest's train_command (or ROBUST_COMMAND) with this device, env count, seed and log dir (python -m
    # rl.cli.train is uav-warp-train), resumed from the log dir's latest checkpoint for the rest of its iterations
    # with ROBUST_RESUME; a run stopped by the cap keeps its policy_best.pt and evaluations.json so far
    cmd=$(python - "${ROBUST_ENTRY:-rpo_full_robust}" "$DEV" "${ROBUST_ENVS:-4096}" "$s" "$d" "$tag" <<'PY'
import json, os, shlex, sys
entry, dev, envs, seed, log_dir, tag = sys.argv[1:]
command = (os.environ.get("ROBUST_COMMAND")
           or json.load(open("checkpoints/MANIFEST.json"))["checkpoints"][entry]["train_command"])
argv = shlex.split(command)[1:]


def put(key, value):  # the option's value replaced, or the option added
    if key in argv:
        argv[argv.index(key) + 1] = value
    else:
        argv.extend((key, value))


for key, value in (("--device", dev), ("--num_envs", envs), ("--seed", seed)):
    put(key, value)
if tag:  # the checkpoint of iteration k is saved after it; --max_iterations more follow it: k + 1 ... total - 1
    from rl.checkpoint import latest_checkpoint
    from rl.cli.train import parse_args
    from rl.training import check_resumable

    resume = latest_checkpoint(log_dir)
    total = parse_args([*argv, "--log_dir", log_dir]).max_iterations  # the command's, else its recipe's
    put("--max_iterations", str(total - check_resumable(resume) - 1))
    argv += ["--resume", resume]
print(shlex.join(["python", "-m", "rl.cli.train", *argv, "--log_dir", log_dir]))
PY
) || { note "robust s$s: no command"; continue; }
    mkdir -p "$d"
    echo "$cmd" > "$d/command$tag.txt"
    # shellcheck disable=SC2086  # cmd is the command line, quoted by shlex
    eval timeout "$t" $cmd > "$d/train$tag.log" 2>&1
    note "robust s$s$tag rc=$?"
    # the training checkpoints: all deleted, or (ROBUST_KEEP_LAST=1) the latest kept for a later ROBUST_RESUME
    if [ "${ROBUST_KEEP_LAST:-0}" = 1 ]; then
      ls "$d"/model_*.pt 2>/dev/null | sort -V | head -n -1 | xargs -r rm -f
    else
      rm -f "$d"/model_*.pt
    fi
  done
  [ -d "$O/robust" ] && tar -czf "$O/robust.tar.gz" -C "$O" robust && rm -rf "$O/robust"
}

part_detcost() {
  local t
  t=$(cap 150) || { note "detcost skipped"; return; }
  timeout "$t" python tools/benchmark.py --num_envs 4096,65536 --steps 200 --repeats 5 --device "$DEV" \
    --compare_env sim.deterministic_contacts=true sim.deterministic_solver=true --out "$O/det_cost.json" \
    > "$O/log_detcost.txt" 2>&1
  note "detcost rc=$?"
}

part_soak() {
  local left t
  # compile the kernels first (a few steps of two families at 64 envs), so that the timed soak's shares go on stepping
  if t=$(cap 200); then
    # shellcheck disable=SC2086  # with the soak's own options: --no_isolation_check compiles other solver kernels
    timeout "$t" python tools/soak.py --num_envs 64 --steps 3 --device "$DEV" ${SOAK_ARGS:-} \
      --scenarios mdp,robust_dr_wind_0-8_latency_0-80ms > "$O/log_soak_warmup.txt" 2>&1
    note "soak warm-up rc=$?"
  else
    note "soak warm-up skipped"
  fi
  left=$(cap "${SOAK_S:-$BUDGET_S}" 60) || { note "soak skipped"; return; }
  note "soak with ${left}s"
  # the soak stops itself 30 s before the limit (writing its report); the timeout is the backstop
  # shellcheck disable=SC2086  # SOAK_ARGS: extra soak options, e.g. --no_isolation_check
  timeout "$left" python tools/soak.py --num_envs 65536 --steps "$STEPS" --device "$DEV" --time_limit_s $((left - 30)) \
    ${SOAK_ARGS:-} --out "$O/soak_cuda.json" > "$O/log_soak.txt" 2>&1
  note "soak rc=$?"
}

for part in $PARTS; do "part_$part"; done
cat "$O/progress.txt"
