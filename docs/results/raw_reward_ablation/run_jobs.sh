#!/usr/bin/env bash
# Run the jobs of a list (one line: run folder, then train.py overrides), two at a time,
# skipping a run whose folder already holds final_eval.json. From the repository root:
#   bash docs/results/raw_reward_ablation/run_jobs.sh docs/results/raw_reward_ablation/jobs_wave1.txt
set -u
export OMP_NUM_THREADS=1
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"   # this checkout's package, not an editable install elsewhere
grep -v '^#' "$1" | xargs -P "${JOBS:-2}" -L 1 bash -c '
  dir=$0
  [ -f "$dir/final_eval.json" ] && exit 0
  rm -rf "$dir"; mkdir -p "$dir"
  python3 scripts/train.py "$@" hydra.run.dir="$dir" > "$dir/stdout.log" 2>&1 || echo "FAILED $dir" >&2
'
