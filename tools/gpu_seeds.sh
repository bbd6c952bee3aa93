#!/usr/bin/env bash
# A recipe's seed spread on one CUDA device: train it at several seeds side by side, then test each run's pick.
#
#   RECIPE=paper SEEDS="0 1 2" TAG=paper bash tools/gpu_seeds.sh OUT_DIR [more uav-warp-train options]
#
# Each seed runs `python tools/train.py --recipe $RECIPE --seed S --device $DEVICE --log_dir OUT_DIR/$TAG/sS ...`
# (all seeds at once, one process each), then `python tools/play.py` of the run folder (its policy_best.pt) on
# PLAY_SCENARIOS (default: table2 for every recipe but paper, mdp for paper) at each test seed of TEST_SEEDS
# (default "1 2"; empty: no plays), 100 trials each. Per run: train.log, wall.txt (seconds from the command's start
# to the end of training, and the start's unix time) and play_seed<k>/play.json; OUT_DIR/$TAG/done.txt when every
# seed has finished. The plays here run on the GPU; the tables in docs/results.md are CPU plays of the same files.
set -u
cd "$(dirname "$0")/.."
O=${1:?usage: tools/gpu_seeds.sh OUT_DIR [uav-warp-train options]}
shift
RECIPE=${RECIPE:-robust}
SEEDS=${SEEDS:-0 1 2}
TAG=${TAG:-$RECIPE}
DEV=${DEVICE:-cuda:0}
TEST_SEEDS=${TEST_SEEDS-1 2}
if [ "$RECIPE" = paper ]; then PLAY_SCENARIOS=${PLAY_SCENARIOS:-mdp}; else PLAY_SCENARIOS=${PLAY_SCENARIOS:-table2}; fi
D="$O/$TAG"
mkdir -p "$D"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}

one_seed() {
  local s=$1 r="$D/s$1"
  shift
  mkdir -p "$r"
  local t0
  t0=$(date +%s)
  python tools/train.py --recipe "$RECIPE" --seed "$s" --device "$DEV" --log_dir "$r" "$@" > "$r/train.log" 2>&1
  echo "rc $? wall_s $(( $(date +%s) - t0 )) start_unix $t0" > "$r/wall.txt"
  for k in $TEST_SEEDS; do
    python tools/play.py --checkpoint "$r" --scenarios "$PLAY_SCENARIOS" --trials 100 --seed "$k" --device "$DEV" \
      --out "$r/play_seed$k" --quiet > "$r/play_seed$k.log" 2>&1
  done
}

for s in $SEEDS; do one_seed "$s" "$@" & done
wait
echo "done $(date -u +%FT%TZ)" > "$D/done.txt"
