#!/usr/bin/env bash
# Reads a training run's greedy success at a higher resolution than its own evaluations,
# beside it and without touching it: each time the run writes a new policy.npz (every
# checkpoint), EPISODES greedy (executed-mean) episodes on random training targets, appended
# as "step success" to WORKDIR.greedy. Evaluations draw on no random stream of the training,
# so this is the random-target half of the criterion at EPISODES episodes for the same run.
# Runs until killed, at nice 15 (one single-threaded process, ~2.3 CPU-s per 100 episodes).
#
#   tools/greedy_beside.sh WORKDIR [EPISODES (default 100)]
set -u
if [ $# -lt 1 ] || [ ! -f "$1/config.json" ]; then
  echo "usage: $0 WORKDIR [EPISODES] (WORKDIR: a training run with a config.json)" >&2
  exit 2
fi
workdir=$1
episodes=${2:-100}
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
cd "$(dirname "$0")/.." || exit 2
last=""
while true; do
  stamp=$(stat -c %Y "$workdir/policy.npz" 2>/dev/null)
  if [ -n "$stamp" ] && [ "$stamp" != "$last" ]; then
    sleep 3  # the checkpoint's files land together; policy.npz is written last
    last=$stamp
    nice -n 15 python tools/greedy_gap.py --workdir "$workdir" --episodes "$episodes" \
      --modes executed_mean 2>/dev/null |
      awk '/ at step /{s=$4} /^executed_mean/{print s, $3}' | tr -d ',' >> "$workdir.greedy"
  fi
  sleep 20
done
