#!/usr/bin/env bash
# Do two checkouts train alike? Six short runs, each at both checkouts, their learning columns compared.
#   usage: same_runs.sh OLD_CHECKOUT NEW_CHECKOUT OUT_DIR     (e.g. a `git worktree` of the older commit, and `.`)
# Each case trains InvertedDoublePendulum-v5 at seed 3 from each checkout's own scripts/train.py (PYTHONPATH
# set to it) and compares every metrics.csv column but the time/ ones, row by row, as text, and
# final_eval.json byte for byte. Cases: att_ppo with the defaults; learned_ret's settings; the terminal reserve
# on; ppo with reward normalisation; and two that evict (a 1,000-transition memory over 6,000 frames), with
# and without the terminal reserve. A case prints "identical" only if every compared byte is.
set -eu
OLD=$(cd "$1" && pwd); NEW=$(cd "$2" && pwd); OUT=$3; rm -rf "$OUT"; mkdir -p "$OUT"
common="env=inverted_double_pendulum frames_per_batch=1000 num_envs=4 eval_every=2 checkpoint_every=0 progress=none seed=3"
cases=(
  "att_ppo|variant=att_ppo total_frames=4000"
  "learned_ret|cell=att_ppo_rn_learned_ret total_frames=4000"
  "terminal|cell=att_ppo_rn_learned_ret_terminal memory_terminal_capacity=1000 total_frames=4000"
  "ppo|variant=ppo reward_norm=true total_frames=4000"
  "terminal_evict|cell=att_ppo_rn_learned_ret_terminal memory_capacity=1000 memory_terminal_capacity=1000 total_frames=6000"
  "plain_evict|variant=att_ppo memory_capacity=1000 memory_sample=500 total_frames=6000"
)
echo "old: $(git -C "$OLD" rev-parse --short HEAD)  new: $(git -C "$NEW" rev-parse --short HEAD)$(git -C "$NEW" diff --quiet HEAD || echo ' (with uncommitted changes)')"
for case in "${cases[@]}"; do
  name=${case%%|*}; overrides=${case#*|}
  for side in old new; do
    root=$([ $side = old ] && echo "$OLD" || echo "$NEW")
    (cd "$root" && OMP_NUM_THREADS=1 PYTHONPATH="$root" python3 scripts/train.py $common $overrides \
        hydra.run.dir="$OUT/$name/$side" > "$OUT/$name.$side.log" 2>&1)
  done
  python3 - "$OUT/$name" "$name" <<'PY'
import csv, sys
folder, name = sys.argv[1:]
def rows(side):
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(open(f"{folder}/{side}/metrics.csv"))]
old, new = rows("old"), rows("new")
columns = [k for k in old[0] if k in new[0]]
same = len(old) == len(new) and all(o[k] == n[k] for o, n in zip(old, new) for k in columns)
only = sorted(set(old[0]) ^ set(new[0]))
final = open(f"{folder}/old/final_eval.json", "rb").read() == open(f"{folder}/new/final_eval.json", "rb").read()
print(f"{name}: {len(old)} rows x {len(columns)} columns {'identical' if same else 'DIFFERENT'}, "
      f"final_eval.json {'identical' if final else 'DIFFERENT'}" + (f"; columns in one only: {only}" if only else ""))
PY
done
