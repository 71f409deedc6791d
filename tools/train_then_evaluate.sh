#!/usr/bin/env bash
# One training experiment as docs/decisions.md records them: single-threaded XLA, pinned to
# one core, then the 200-rollout evaluation. Kept in the repository because a machine's
# scratch space (and every hand-written copy of this script) does not outlive the machine.
#
#   tools/train_then_evaluate.sh CORE WORKDIR [agents.train args...]
#
# A new WORKDIR needs --env/--seed/--preset; an existing one resumes (or, with
# --set total_steps=N, is extended). Writes WORKDIR.train.log, WORKDIR.eval.log and
# WORKDIR.pgid (kill -STOP/-CONT/-TERM -- -$(cat WORKDIR.pgid) pauses, resumes, stops it).
set -u
if [ $# -lt 2 ]; then
  echo "usage: $0 CORE WORKDIR [agents.train args...] (CORE: a cpu index for taskset)" >&2
  exit 2
fi
# Its own process group, so that the pgid it records never names the caller's group.
if [ "$(ps -o pgid= $$ | tr -d ' ')" != "$$" ]; then
  exec setsid "$0" "$@"
fi
core=$1
workdir=$2
shift 2
export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
mkdir -p "$(dirname "$workdir")"
ps -o pgid= $$ | tr -d ' ' > "$workdir.pgid"
taskset -c "$core" python -m agents.train --workdir "$workdir" --noprogress "$@" \
  >> "$workdir.train.log" 2>&1 || exit $?
taskset -c "$core" python -m analysis.evaluate --workdir "$workdir" --rollouts 200 --novideo \
  >> "$workdir.eval.log" 2>&1
