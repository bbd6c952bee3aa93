#!/usr/bin/env bash
# The whole results pipeline: train the MDP policies, fine-tune each POMDP scenario from them,
# evaluate every policy and the Lee-EKF baseline on the same seeded held-out trials, tabulate.
#
#   bash tools/reproduce.sh                      # the reference recipe on a GPU (4096 envs, 500 + 500 its)
#   NUM_ENVS=64 ITERS=2 FT_ITERS=1 TRIALS=8 SCENARIOS="flicker_0.3" ABLATION=0 bash tools/reproduce.sh  # smoke
#   ROBUST_ONLY=1 bash tools/reproduce.sh        # only the one-policy recipe (below)
#
# The paper protocol without its std ceiling (`--agent std_ceiling=null`; docs/recipes/paper.md).
# Environment knobs: OUT (default logs/reproduce), NUM_ENVS, ITERS (MDP iterations), FT_ITERS
# (fine-tuning iterations), TRIALS, SEED (training seed), EVAL_SEED (held-out trial seed), SCENARIOS
# (POMDP rows; default the nine non-mdp rows of the reference table), ABLATION (1: also the ablation
# algorithms on the three ablation scenarios), DEVICE (default auto), PICK (N > 0: each fine-tuning's row is
# its best saved checkpoint on N validation trials of seed 11, tools/pick_checkpoint.py; default 0: the last).
# ROBUST (default 1): also the one-policy recipe — rpo_full and ppo trained from scratch on the `robust` scenario
# with `--task soft_landing` (ROBUST_ITERS iterations, default 500), rpo_full with each of ROBUST_SEEDS (default
# "0 1 2"), ppo with the first; every one evaluated on all Table-2 rows with EVAL_SEED and EVAL_SEED2 (default 2)
# and the rpo_full seeds' spread tabulated (tools/research/spread.py). ROBUST_ONLY=1 runs only that part.
# ROBUST_TEACHER (default 1): also rpo_full with each of ROBUST_SEEDS (and ppo with the first) cloned from the gated
# Lee-EKF and with its imitation term kept in the RL loss (TEACHER_ARGS), one command per seed: TEACHER_ITERS
# iterations (default 500) with the default safe-landing bonus, then BONUS_ITERS more (default 500; 0: none) with
# the bonus raised to BONUS (default 800) by the reward curriculum (--curriculum, a 50-update critic warm-up after
# the switch); evaluated and spread alike. ROBUST_VALIDATION (default "mdp,flicker_0.3,flicker_0.5,noise_0.2";
# empty: off): those runs also evaluate themselves on 100 validation trials (seed 11) of these rows every 50
# iterations from TEACHER_ITERS on and at the end (--eval_every), and the policy with the most safe landings there
# (policy_best.pt) is the one evaluated.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-logs/reproduce}
NUM_ENVS=${NUM_ENVS:-4096}
ITERS=${ITERS:-500}
FT_ITERS=${FT_ITERS:-500}
TRIALS=${TRIALS:-100}
SEED=${SEED:-0}
EVAL_SEED=${EVAL_SEED:-1}
DEVICE=${DEVICE:-auto}
PICK=${PICK:-0}
ABLATION=${ABLATION:-1}
ROBUST=${ROBUST:-1}
ROBUST_ONLY=${ROBUST_ONLY:-0}
ROBUST_ITERS=${ROBUST_ITERS:-500}
ROBUST_SEEDS=${ROBUST_SEEDS:-"0 1 2"}
ROBUST_TEACHER=${ROBUST_TEACHER:-1}
TEACHER_ITERS=${TEACHER_ITERS:-500}
TEACHER_ARGS=${TEACHER_ARGS:-"--teacher lee_ekf:gated --bc action_std=0.05 rl_coef=300 critic_warmup=50 teacher_join_descent=true \
teacher_join_speed=0.2 teacher_join_speed_gain=0.5 \
--agent algorithm.learning_rate=1e-4 algorithm.desired_kl=0.002"}
# ppo on the teacher recipe: its action-std floor (0.3) lowered to the recipe's exploration std (repeated --agent
# lists add up)
PPO_TEACHER_AGENT=(--agent "actor.distribution_cfg.std_range=(0.001, 2.0)")
BONUS=${BONUS:-800}
BONUS_ITERS=${BONUS_ITERS:-500}
CURRICULUM=""
[ "$BONUS_ITERS" -gt 0 ] && CURRICULUM="--curriculum $TEACHER_ITERS:soft_landing.safe_landing_bonus=$BONUS --curriculum_warmup 50"
ROBUST_VALIDATION=${ROBUST_VALIDATION-"mdp,flicker_0.3,flicker_0.5,noise_0.2"}
VALIDATION_ARGS=""
[ -n "$ROBUST_VALIDATION" ] && VALIDATION_ARGS="--eval_every 50 --eval_start $TEACHER_ITERS \
--eval_scenarios $ROBUST_VALIDATION --eval_metric safe_landings"
EVAL_SEED2=${EVAL_SEED2:-2}
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
rows() { python -c "import tasks; print(' '.join(n for n in tasks.$1 if n != 'mdp'))" 2>/dev/null; }
SCENARIOS=${SCENARIOS:-$(rows SCENARIOS)}
ABLATION_SCENARIOS=$(rows ABLATION_SCENARIOS)
mkdir -p "$OUT/checkpoints"

train() {  # algo scenario [--init_from CKPT]
  local algo=$1 scen=$2; shift 2
  local iters=$ITERS; [ "$scen" = mdp ] || iters=$FT_ITERS
  python tools/train.py --recipe paper --eval_every 0 --agent std_ceiling=null --num_envs "$NUM_ENVS" --algo "$algo" \
    --scenario "$scen" --max_iterations "$iters" --seed "$SEED" --device "$DEVICE" --log_dir "$OUT/logs/${algo}_${scen}" "$@"
  local best=policy_small.pt
  if [ "$scen" != mdp ] && [ "$PICK" -gt 0 ]; then
    python tools/pick_checkpoint.py --log_dir "$OUT/logs/${algo}_${scen}" --scenario "$scen" --trials "$PICK" \
      --seed 11 --device "$DEVICE"
    best=policy_best.pt
  fi
  cp "$OUT/logs/${algo}_${scen}/$best" "$OUT/checkpoints/${algo}_${scen}.pt"
}
evaluate() {  # algo scenario
  python tools/play.py --checkpoint "$OUT/checkpoints/$1_$2.pt" --scenarios "$2" --trials "$TRIALS" \
    --seed "$EVAL_SEED" --device "$DEVICE" --out "$OUT/play/$1_$2"
}

robust() {  # algo seed [name iterations extra train args...]
  local name=${3:-"$1_robust_s$2"} iters=${4:-$ROBUST_ITERS}
  python tools/train.py --recipe paper --eval_every 0 --agent std_ceiling=null --num_envs "$NUM_ENVS" --algo "$1" \
    --scenario robust --task soft_landing \
    --max_iterations "$iters" --seed "$2" --device "$DEVICE" --log_dir "$OUT/logs/$name" "${@:5}"
  local kept=policy_small.pt
  [ -f "$OUT/logs/$name/policy_best.pt" ] && kept=policy_best.pt  # chosen on validation trials (--eval_every)
  cp "$OUT/logs/$name/$kept" "$OUT/checkpoints/$name.pt"
  local e
  for e in "$EVAL_SEED" "$EVAL_SEED2"; do
    python tools/play.py --checkpoint "$OUT/checkpoints/$name.pt" --scenarios table2 --trials "$TRIALS" \
      --seed "$e" --device "$DEVICE" --out "$OUT/play/${name}_seed$e"
  done
}
if [ "$ROBUST" = 1 ] || [ "$ROBUST_ONLY" = 1 ]; then
  first=""
  for s in $ROBUST_SEEDS; do robust rpo_full "$s"; first=${first:-$s}; done
  robust ppo "$first"
  python tools/research/spread.py --out "$OUT/robust_spread.md" "$OUT"/play/rpo_full_robust_s*_seed"$EVAL_SEED"/play.json
  if [ "$ROBUST_TEACHER" = 1 ]; then
    # shellcheck disable=SC2086  # VALIDATION_ARGS, CURRICULUM and TEACHER_ARGS are lists of arguments
    for s in $ROBUST_SEEDS; do
      robust rpo_full "$s" "rpo_full_robust_teacher_s$s" "$((TEACHER_ITERS + BONUS_ITERS))" $VALIDATION_ARGS \
        $CURRICULUM $TEACHER_ARGS
    done
    # ppo on the same recipe (the first seed), its action-std floor lowered (PPO_TEACHER_AGENT)
    robust ppo "$first" "ppo_robust_teacher_s$first" "$((TEACHER_ITERS + BONUS_ITERS))" $VALIDATION_ARGS \
      $CURRICULUM $TEACHER_ARGS "${PPO_TEACHER_AGENT[@]}"
    for e in "$EVAL_SEED" "$EVAL_SEED2"; do
      python tools/research/spread.py --out "$OUT/robust_teacher_spread_seed$e.md" \
        "$OUT"/play/rpo_full_robust_teacher_s[0-9]*_seed"$e"/play.json
    done
  fi
  [ "$ROBUST_ONLY" = 1 ] && exit 0
fi

algos=(rpo_full ppo)
[ "$ABLATION" = 1 ] && algos+=(rpo rpo_critic rpo_lstm)
for algo in "${algos[@]}"; do
  train "$algo" mdp
  evaluate "$algo" mdp
  for scen in $SCENARIOS; do
    case "$algo" in rpo_full|ppo) ;; *) [[ " $ABLATION_SCENARIOS " == *" $scen "* ]] || continue ;; esac
    train "$algo" "$scen" --init_from "$OUT/checkpoints/${algo}_mdp.pt"
    evaluate "$algo" "$scen"
  done
done
for mode in naive gated; do
  python tools/play.py --controller "lee_ekf:$mode" --scenarios "mdp,${SCENARIOS// /,}" --trials "$TRIALS" \
    --seed "$EVAL_SEED" --device "$DEVICE" --out "$OUT/play/lee_ekf_$mode"
done

args=()
for algo in "${algos[@]}"; do
  files=("$OUT"/play/"${algo}"_*/play.json)
  args+=("--$algo" "${files[@]}")
done
python tools/tables.py "${args[@]}" --lee_ekf "$OUT/play/lee_ekf_naive/play.json" \
  --lee_ekf_gated "$OUT/play/lee_ekf_gated/play.json" \
  --curves "$(ls "$OUT"/logs/rpo_full_mdp/events.out.tfevents.* | head -1)" \
           "$(ls "$OUT"/logs/ppo_mdp/events.out.tfevents.* | head -1)" \
  --out "$OUT/tables"
