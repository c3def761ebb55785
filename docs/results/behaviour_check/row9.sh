#!/bin/bash
# usage: bash docs/results/behaviour_check/row9.sh COMMIT  (from the repository)
# Trains att_ppo (reward normalisation on) on Walker2d-v5 at 500 frames per iteration, seed 0, from a worktree at
# COMMIT, stops it after 10 iterations and prints iteration 9's loss/critic as metrics.csv has it (text, exact).
c=$1; wt=/tmp/row9_wt_$c; run=/tmp/row9_run_$c
[ -d $wt ] || git worktree add -q --detach $wt $c
rm -rf $run
(cd $wt && OMP_NUM_THREADS=1 PYTHONPATH=$wt exec python3 scripts/train.py experiment=ratio_screen env=walker2d \
    cell=att_ppo_rn ratio=fpb500 seed=0 hydra.run.dir=$run > $run.log 2>&1) &
pid=$!
while [ ! -f $run/metrics.csv ] || [ $(wc -l < $run/metrics.csv) -lt 11 ]; do sleep 2; kill -0 $pid 2>/dev/null || break; done
kill $pid 2>/dev/null; wait $pid 2>/dev/null
python3 -c "import csv, sys; rows = list(csv.DictReader(open(sys.argv[1]))); print(rows[9]['loss/critic'] if len(rows) > 9 else 'short')" $run/metrics.csv
