#!/bin/bash
# Regenerate the committed tables and figures of docs/results from their committed runs, with the tools.
#
# usage: bash docs/results/regenerate.sh OUT
#
# OUT (created if absent) gets the same layout as docs/results: OUT/quick/results.md is what
# docs/results/quick/results.md should be, and so on; OUT/logs/<step>.stdout is each tool's output (the
# output folder written as OUT, then its exit status). The check: every file OUT/<folder>/<file> the same,
# byte for byte, as docs/results/<folder>/<file>. The script ends by comparing them itself (cmp), a line
# per file: "same", "DIFFERS" or "not committed". Two regenerations at two commits compare the same way
# (diff -r OUT1 OUT2, logs included), which is how a change to the tools is shown to keep every number.
#
# Known differences from the committed files:
# - ratio_screen/ppo_*_ratios/runs.csv: their runs were read from a copy at /tmp/ratio_ppo; here the copy
#   is OUT/copies/<three|four>/ratio_ppo, read from its parent folder, so the path column lacks "/tmp/".
#
# Slow steps (a few minutes on two cores): ratio_screen and thesis9. Run from anywhere; it works in the
# repository that holds it (the tools of that checkout, its docs/results).
set -u
[ $# -eq 1 ] || { echo "usage: bash $0 OUT" >&2; exit 2; }
mkdir -p "$1" && O=$(cd "$1" && pwd)
cd "$(dirname "$0")/../.." || exit 1
export PYTHONPATH=$PWD OMP_NUM_THREADS=1
ROOT=$PWD R=docs/results  # relative: the tables name the folders as given (docs/results/thesis9/runs)
mkdir -p "$O/logs"

# run NAME COMMAND...: the command's stdout (OUT for the output folder) and exit status to logs/NAME.stdout
run() {
    local name=$1; shift
    echo "== $name" >&2
    "$@" 2> "$O/logs/$name.stderr" | sed "s#$O#OUT#g" > "$O/logs/$name.stdout"
    echo "rc=${PIPESTATUS[0]}" >> "$O/logs/$name.stdout"
}

run ip_spread python3 scripts/plot_columns.py $R/ip_spread/runs --columns train/episode_return train/entropy \
    train/spread_signal --smooth 3 --after 30000 --out $O/ip_spread/columns.png
run memory_sample python3 scripts/compare_runs.py $R/memory_sample/runs --reference $R/thesis9/runs \
    --variant att_ppo --reward-norm true --label memory_sample=1500 --reference-label "thesis9 att_ppo_rn" \
    --out $O/memory_sample
run paired_sample python3 scripts/compare_runs.py $R/paired_sample/runs/*/rnTrue/att_ppo/memory_sample1500 \
    --reference $R/paired_sample/runs/*/rnTrue/att_ppo/memory_sampleNone --paired \
    --label sampled --reference-label exact --out $O/paired_sample
run quick python3 scripts/plot_curves.py $R/quick/runs --out $O/quick
run ablation python3 scripts/ablation_table.py $R/raw_reward_ablation/runs/ablation --out $O/raw_reward_ablation
run confirmation python3 scripts/plot_curves.py $R/quick/runs/InvertedDoublePendulum-v5 \
    $R/raw_reward_ablation/runs/final/InvertedDoublePendulum-v5 --out $O/raw_reward_ablation/confirmation
run confirmation_ip python3 scripts/plot_curves.py $R/quick/runs/InvertedPendulum-v5 \
    --out $O/raw_reward_ablation/confirmation_ip
run confirm_on python3 scripts/screen_table.py $R/temperature_confirm/runs/*/rnTrue --reference $R/thesis9/runs \
    --out $O/temperature_confirm/rn_on
run confirm_off python3 scripts/screen_table.py $R/temperature_confirm/runs/*/rnFalse --reference $R/thesis9/runs \
    --out $O/temperature_confirm/rn_off
run temperature_screen python3 scripts/screen_table.py $R/temperature_screen/runs --reference $R/thesis9/runs \
    --corners $R/temperatures/runs --out $O/temperature_screen
run temperatures python3 scripts/plot_temperatures.py $R/temperatures/runs --baseline-runs $R/thesis9/runs \
    --out $O/temperatures
S=$R/temperature_screen/runs; C=rnTrue/att_ppo/att_ppo_rn_learned_ret_beta_ret100.0_beta_critic10.0
run terminal_screen python3 scripts/screen_table.py $R/terminal_screen/runs $S/InvertedPendulum-v5/$C \
    $S/InvertedDoublePendulum-v5/$C $S/Hopper-v5/$C --reference $R/thesis9/runs --out $O/terminal_screen
T9=$R/thesis9/runs/InvertedPendulum-v5/rnTrue/ppo
run ip_columns python3 scripts/plot_columns.py $T9/seed0 $T9/seed1 $T9/seed2 $S/InvertedPendulum-v5/$C \
    $R/terminal_screen/runs/InvertedPendulum-v5 --by cell --columns train/episode_return train/entropy \
    train/spread_signal --smooth 3 --after 40000 --out $O/terminal_screen/ip_columns.png
run against_learned_ret python3 scripts/compare_runs.py $R/terminal_screen/runs --reference $S/InvertedPendulum-v5/$C \
    $S/InvertedDoublePendulum-v5/$C $S/Hopper-v5/$C --variant att_ppo --reward-norm true \
    --out $O/terminal_screen/against_learned_ret --label "terminal reserve"
run signals_on python3 -m torchrl_attention.experiments training_signals $R/thesis9/runs --reward-norm true \
    --figure --out $O/thesis9/signals_rn_on
run signals_off python3 -m torchrl_attention.experiments training_signals $R/thesis9/runs --reward-norm false \
    --figure --out $O/thesis9/signals_rn_off

# ratio_screen's choice: ppo's runs only, each ratio its own group, the 2,000-frame ones thesis9's seeds 0-2
# (ppo_three_ratios: before the 250-frame runs; ppo_four_ratios: with them)
for n in three four; do
    copy=$O/copies/$n/ratio_ppo
    rm -rf "$copy" && mkdir -p "$copy"
    for run_dir in $R/ratio_screen/runs/*/rnTrue/ppo/fpb*; do  # the screen's seeds 0-2 (the verdict's 3-4 later)
        [ $n = three ] && [ "$(basename $run_dir)" = fpb250 ] && continue
        task=${run_dir#$R/ratio_screen/runs/}
        mkdir -p "$copy/$task" && for s in 0 1 2; do cp -r $run_dir/seed$s "$copy/$task/"; done
    done
    for t in $R/thesis9/runs/*; do for s in 0 1 2; do
        mkdir -p "$copy/thesis9/$(basename $t)" && cp -r $t/rnTrue/ppo/seed$s "$copy/thesis9/$(basename $t)/"
    done; done
    (cd "$O/copies/$n" && run ratio_$n python3 "$ROOT/scripts/plot_curves.py" ratio_ppo --by-ratio \
        --baseline ppo@2000 --out $O/ratio_screen/ppo_${n}_ratios)
done
# screen_copy DEST FPB...: ratio_screen's ppo and att_ppo runs with reward normalisation, seeds 0-2 (the
# screen's; the verdict adds seeds 3-4 to the same folders), at each FPB frames per iteration, into DEST
screen_copy() {
    local dest=$1 t v f s; shift
    for t in $R/ratio_screen/runs/*; do for v in ppo att_ppo; do for f in "$@"; do for s in 0 1 2; do
        mkdir -p "$dest/$(basename $t)/rnTrue/$v/fpb$f" && cp -r $t/rnTrue/$v/fpb$f/seed$s "$dest/$(basename $t)/rnTrue/$v/fpb$f/"
    done; done; done; done
}
# att_ppo against ppo at 500 frames per iteration (the chosen ratio) and at 1,000, and what else differs at 500
for f in 500 1000; do
    rm -rf "$O/copies/at$f" && screen_copy "$O/copies/at$f/at$f" $f
    (cd "$O/copies/at$f" && run att_vs_ppo_$f python3 "$ROOT/scripts/plot_curves.py" at$f --by-ratio \
        --baseline ppo@$f --columns 3 --out $O/ratio_screen/att_vs_ppo_$f)
done
(cd "$O/copies/at500" && run signals_500 python3 -m torchrl_attention.experiments training_signals at500 \
    --reward-norm true --columns train/advantage_std train/spread_signal train/entropy train/kl_approx \
    train/clip_fraction --out $O/ratio_screen/signals_500)
# both variants at the three ratios, against ppo at the chosen one (500); 2,000 is thesis9's seeds 0-2
copy=$O/copies/both/both_ratios
rm -rf "$O/copies/both" && screen_copy "$copy" 1000 500
for t in $R/thesis9/runs/*; do for v in ppo att_ppo; do for s in 0 1 2; do
    mkdir -p "$copy/thesis9/$(basename $t)/$v" && cp -r $t/rnTrue/$v/seed$s "$copy/thesis9/$(basename $t)/$v/"
done; done; done
(cd "$O/copies/both" && run both_three_ratios python3 "$ROOT/scripts/plot_curves.py" both_ratios --by-ratio \
    --baseline ppo@500 --columns 3 --out $O/ratio_screen/both_three_ratios)
# the verdict at the chosen ratio: att_ppo against ppo at 500 frames per iteration, both reward settings, seeds 0-4
run verdict_500 python3 scripts/plot_curves.py $R/ratio_screen/runs/*/rn*/*/fpb500 --baseline ppo --columns 3 \
    --out $O/ratio_screen/verdict_500
# what else differs at the verdict: the training signals of its runs, seeds 0-4, each reward setting
for rn in on off; do
    run signals_verdict_500_$rn python3 -m torchrl_attention.experiments training_signals \
        $R/ratio_screen/runs/*/rn*/*/fpb500 --reward-norm $([ $rn = on ] && echo true || echo false) \
        --columns train/advantage_std train/spread_signal train/entropy train/kl_approx train/clip_fraction \
        --figure --out $O/ratio_screen/signals_verdict_500_rn_$rn
done
# how soon att_ppo's mean curve reaches ppo's final return at the verdict (share 0.5: in half the frames)
run reach_verdict_500 python3 -m torchrl_attention.experiments reach_table $R/ratio_screen/runs/*/rn*/*/fpb500 \
    --out $O/ratio_screen/reach_verdict_500
# memory_ratio: att_ppo with a 1,500-transition memory at 500 frames per iteration, paired with the default's
copy=$O/copies/memory_ratio
rm -rf "$copy" && mkdir -p "$copy/at500_6000" && cp -r $R/memory_ratio/runs "$copy/memory_1500"
for t in Hopper-v5 InvertedDoublePendulum-v5 InvertedPendulum-v5; do
    mkdir -p "$copy/at500_6000/$t/rnTrue/att_ppo/fpb500"
    for s in 0 1 2; do cp -r $R/ratio_screen/runs/$t/rnTrue/att_ppo/fpb500/seed$s "$copy/at500_6000/$t/rnTrue/att_ppo/fpb500/"; done
done
(cd "$copy" && run memory_ratio python3 "$ROOT/scripts/compare_runs.py" memory_1500 --reference at500_6000 \
    --variant att_ppo --reward-norm true --label "memory 1,500" --reference-label "memory 6,000 (default)" --paired \
    --out $O/memory_ratio/against_default)
# reuse_screen: the memory in the policy update (ppo and att_ppo with reuse) and the residual critic at 500 frames
# per iteration, against ppo and att_ppo at 500 (ratio_screen's runs of the six tasks, seeds 0-2: reproduced)
copy=$O/copies/reuse/reuse_screen
rm -rf "$O/copies/reuse" && mkdir -p "$copy" && cp -r $R/reuse_screen/runs/. "$copy/"
for t in Hopper-v5 Walker2d-v5 HalfCheetah-v5 InvertedDoublePendulum-v5 Pusher-v5 InvertedPendulum-v5; do
    for v in ppo att_ppo; do for s in 0 1 2; do
        mkdir -p "$copy/$t/rnTrue/$v/reuse0_residualFalse/fpb500"
        cp -r $R/ratio_screen/runs/$t/rnTrue/$v/fpb500/seed$s "$copy/$t/rnTrue/$v/reuse0_residualFalse/fpb500/"
    done; done
done
(cd "$O/copies/reuse" && run reuse_against_ppo python3 "$ROOT/scripts/plot_curves.py" reuse_screen --by-cell \
    --baseline ppo_rn --columns 3 --out $O/reuse_screen/against_ppo)
(cd "$O/copies/reuse" && run reuse_against_ppo_reuse python3 "$ROOT/scripts/plot_curves.py" \
    reuse_screen/*/rnTrue/*/reuse2_residualFalse --by-cell --baseline ppo_rn_reuse --columns 3 \
    --out $O/reuse_screen/against_ppo_reuse)
# each design against its own variant without it, paired by seed
for d in ppo:reuse2_residualFalse:"ppo with reuse" att_ppo:reuse2_residualFalse:"att_ppo with reuse" \
         att_ppo:reuse0_residualTrue:"att_ppo, residual critic"; do
    IFS=: read -r v cell label <<< "$d"
    (cd "$O/copies/reuse" && run paired_${v}_$cell python3 "$ROOT/scripts/compare_runs.py" reuse_screen/*/rnTrue/$v/$cell \
        --reference reuse_screen/*/rnTrue/$v/reuse0_residualFalse --variant $v --reward-norm true --label "$label" \
        --reference-label "$v" --paired --out $O/reuse_screen/paired_${v}_$cell)
done
# what reuse changes beside the data: the policy's step (KL), its entropy, the actor's learning rate (GePPO's rule)
for t in HalfCheetah-v5 InvertedDoublePendulum-v5; do
    (cd "$O/copies/reuse" && run reuse_columns_$t python3 "$ROOT/scripts/plot_columns.py" \
        reuse_screen/$t/rnTrue/*/reuse0_residualFalse reuse_screen/$t/rnTrue/*/reuse2_residualFalse --by cell \
        --columns train/kl_approx train/entropy reuse/actor_lr --smooth 5 --after 20000 \
        --out $O/reuse_screen/columns_$t.png)
done
# the residual critic's signals: against att_ppo (the training columns), and against the reuse designs of the
# same commit (the critics' held-out explained variance, which the att_ppo runs predate)
(cd "$O/copies/reuse" && run residual_signals python3 -m torchrl_attention.experiments training_signals \
    reuse_screen/*/rnTrue/att_ppo/reuse0_* --by-cell --variant att_ppo_rn_residual --reference-variant att_ppo_rn \
    --columns train/advantage_std train/entropy train/kl_approx train/clip_fraction loss/critic \
    --out $O/reuse_screen/residual_signals)
for ref in ppo_rn_reuse att_ppo_rn_reuse; do
    (cd "$O/copies/reuse" && run residual_ev_$ref python3 -m torchrl_attention.experiments training_signals \
        reuse_screen --by-cell --variant att_ppo_rn_residual --reference-variant $ref \
        --columns critic/explained_variance critic/explained_variance_mc --out $O/reuse_screen/residual_ev_$ref)
done
# reuse_adapt: reuse without GePPO's learning-rate rule (reuse.adapt_lr=false), paired with reuse_screen's runs
# with it and with the same variant without reuse (ratio_screen's, copied above)
for v in ppo att_ppo; do
    run adapt_$v python3 scripts/compare_runs.py $R/reuse_adapt/runs/*/rnTrue/$v/reuse2_residualFalse \
        --reference $R/reuse_screen/runs/*/rnTrue/$v/reuse2_residualFalse --variant $v --reward-norm true \
        --label "reuse, adapt_lr=false" --reference-label "reuse (GePPO's rule)" --paired --out $O/reuse_adapt/against_rule_$v
    (cd "$O/copies/reuse" && run adapt_noreuse_$v python3 "$ROOT/scripts/compare_runs.py" \
        "$ROOT"/$R/reuse_adapt/runs/*/rnTrue/$v/reuse2_residualFalse \
        --reference reuse_screen/*/rnTrue/$v/reuse0_residualFalse --variant $v --reward-norm true \
        --label "reuse, adapt_lr=false" --reference-label "$v" --paired --out $O/reuse_adapt/against_$v)
done
# reuse_band: the smaller band alone (loss.clip_epsilon=0.1, no reuse), paired with the same variant at 0.2
# (ratio_screen's runs, copied above) and with reuse at the same band without the learning-rate rule (reuse_adapt)
for v in ppo att_ppo; do
    (cd "$O/copies/reuse" && run band_$v python3 "$ROOT/scripts/compare_runs.py" \
        "$ROOT"/$R/reuse_band/runs/*/rnTrue/$v/reuse0_residualFalse \
        --reference reuse_screen/*/rnTrue/$v/reuse0_residualFalse --variant $v --reward-norm true \
        --label "clip_epsilon=0.1" --reference-label "$v (0.2)" --paired --out $O/reuse_band/against_$v)
    run band_reuse_$v python3 scripts/compare_runs.py $R/reuse_adapt/runs/*/rnTrue/$v/reuse2_residualFalse \
        --reference $R/reuse_band/runs/*/rnTrue/$v/reuse0_residualFalse --variant $v --reward-norm true \
        --label "reuse, band 0.1, adapt_lr=false" --reference-label "band 0.1, no reuse" --paired \
        --out $O/reuse_band/reuse_against_band_$v
done
# critic_shadow at both protocols: each critic's held-out accuracy beside the other, and the policy update's
# signals at the thesis protocol (train/spread_signal is in these runs, not in thesis9's), with thesis9's 5-seed verdicts
run critic_shadow python3 -m torchrl_attention.experiments critic_table $R/critic_shadow/runs --out $O/critic_shadow/both \
    --verdicts 2000=$R/thesis9/results.csv 500=$R/ratio_screen/verdict_500/results.csv
run critic_shadow_signals_2000 python3 -m torchrl_attention.experiments training_signals $R/critic_shadow/runs/*/rnTrue/*/fpb2000 \
    --reward-norm true --columns train/advantage_std train/spread_signal train/entropy train/kl_approx train/clip_fraction \
    --verdicts $R/thesis9/results.csv --figure --out $O/critic_shadow/signals_2000
# bisim_screen: the encoder objective (bisim.coeff=1) at 500 frames per iteration, against ppo (ratio_screen's runs),
# ppo with reuse (reuse_screen's) and att_ppo (critic_shadow's made on the screen's machine, the screen's own
# reruns of seed 0 elsewhere), all reproduced at the screen's commit with the objective off
copy=$O/copies/bisim/bisim_screen
rm -rf "$O/copies/bisim" && mkdir -p "$copy" && cp -r $R/bisim_screen/runs/. "$copy/"
for t in Hopper-v5 Walker2d-v5 HalfCheetah-v5 InvertedDoublePendulum-v5 Pusher-v5 InvertedPendulum-v5; do
    mkdir -p "$copy/$t/rnTrue/ppo/reuse0_bisim0.0/fpb500" "$copy/$t/rnTrue/ppo/reuse2_bisim0.0/fpb500" \
        "$copy/$t/rnTrue/att_ppo/reuse0_bisim0.0/fpb500"
    for s in 0 1 2; do
        cp -r $R/ratio_screen/runs/$t/rnTrue/ppo/fpb500/seed$s "$copy/$t/rnTrue/ppo/reuse0_bisim0.0/fpb500/"
        cp -r $R/reuse_screen/runs/$t/rnTrue/ppo/reuse2_residualFalse/fpb500/seed$s "$copy/$t/rnTrue/ppo/reuse2_bisim0.0/fpb500/"
        [ -d "$copy/$t/rnTrue/att_ppo/reuse0_bisim0.0/fpb500/seed$s" ] || \
            cp -r $R/critic_shadow/runs/$t/rnTrue/att_ppo/fpb500/seed$s "$copy/$t/rnTrue/att_ppo/reuse0_bisim0.0/fpb500/"
    done
done
for b in ppo_rn att_ppo_rn ppo_rn_reuse; do
    (cd "$O/copies/bisim" && run bisim_against_$b python3 "$ROOT/scripts/plot_curves.py" bisim_screen --by-cell \
        --baseline $b --columns 3 --out $O/bisim_screen/against_$b)
done
for b in ppo_rn ppo_rn_reuse; do  # the same runs: their figure and run lists are against_att_ppo_rn's
    rm -f $O/bisim_screen/against_$b/{curves_rn_on.png,runs.csv,costs.csv,aggregate.csv}
done
(cd "$O/copies/bisim" && run bisim_paired python3 "$ROOT/scripts/compare_runs.py" bisim_screen/*/rnTrue/att_ppo/reuse0_bisim1.0 \
    --reference bisim_screen/*/rnTrue/att_ppo/reuse0_bisim0.0 --variant att_ppo --reward-norm true \
    --label "att_ppo, bisim.coeff=1" --reference-label "att_ppo" --paired --out $O/bisim_screen/paired)
(cd "$O/copies/bisim" && run bisim_signals python3 -m torchrl_attention.experiments training_signals \
    bisim_screen/*/rnTrue/att_ppo --by-cell --variant att_ppo_rn_bisim --reference-variant att_ppo_rn \
    --columns critic/explained_variance critic/explained_variance_mc loss/bisim train/advantage_std \
    --out $O/bisim_screen/signals)
run thesis9 python3 scripts/plot_curves.py $R/thesis9/runs --out $O/thesis9 --expect thesis9 --columns 3
run reach_thesis9 python3 -m torchrl_attention.experiments reach_table $R/thesis9/runs --out $O/thesis9/reach

# the check: each file made against the committed one of the same path
cd "$O" && find . -path ./logs -prune -o -path ./copies -prune -o -type f -print | sort | while read -r f; do
    if [ ! -f "$ROOT/$R/${f#./}" ]; then echo "not committed  ${f#./}"
    elif cmp -s "$f" "$ROOT/$R/${f#./}"; then echo "same           ${f#./}"
    else echo "DIFFERS        ${f#./}"; fi
done
