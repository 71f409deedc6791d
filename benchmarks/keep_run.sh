#!/usr/bin/env bash
# Copies a training run's small files (config.json, log.csv, summary.json,
# evaluation*/metrics.json) into benchmarks/runs/NAME, so that BUILD_NOTES' numbers outlive
# the machine's scratch space; commit them. Safe on a run still in progress (files are
# written atomically; a missing summary or evaluation is skipped).
#
#   benchmarks/keep_run.sh WORKDIR NAME
set -eu
if [ $# -ne 2 ]; then
  echo "usage: $0 WORKDIR NAME (NAME: a folder under benchmarks/runs/)" >&2
  exit 2
fi
src=$1
dst="$(dirname "$0")/runs/$2"
if [ ! -f "$src/config.json" ]; then
  echo "$src has no config.json: not a training workdir" >&2
  exit 2
fi
mkdir -p "$dst"
for f in config.json log.csv summary.json; do
  [ -f "$src/$f" ] && cp "$src/$f" "$dst/"
done
for d in "$src"/evaluation*; do
  [ -f "$d/metrics.json" ] || continue
  mkdir -p "$dst/$(basename "$d")"
  cp "$d/metrics.json" "$dst/$(basename "$d")/"
done
echo "kept $src in $dst"
