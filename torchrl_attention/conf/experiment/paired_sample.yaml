# @package _global_
# The sampled critic against the exact one on paired seeds: att_ppo with reward normalisation (cell att_ppo_rn)
# at the thesis protocol, memory_sample=1500 (the app's default: each critic minibatch step attends over a random
# quarter of the 6,000-transition memory) and memory_sample=null (the whole memory), each on the same seeds 10-19,
# never used by an earlier preset, on InvertedDoublePendulum and Pusher: 2 x 2 x 10 = 40 runs. The difference
# (sampled - exact) is taken seed by seed. Run folders have fixed names and skip_complete is on: rerunning the
# same command after an interruption skips the finished runs and continues the partial ones.
#   python scripts/train.py -m experiment=paired_sample hydra/launcher=local
total_frames: 100000
frames_per_batch: 2000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has both critics at the same seeds
      seed: range(10,20)
      env: inverted_double_pendulum,pusher
      memory_sample: 1500,null
      cell: att_ppo_rn
  sweep:
    dir: multirun/paired_sample
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/memory_sample${memory_sample}/seed${seed}
