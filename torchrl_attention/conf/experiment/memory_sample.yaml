# @package _global_
# att_ppo with the critic's sampled softmax (memory_sample=1500: each minibatch step
# attends over a fresh random quarter of the 6,000-transition memory), reward normalisation on (cell
# att_ppo_rn), on the three tasks where attention is ahead of ppo in thesis9: InvertedDoublePendulum,
# Pusher and Reacher, seeds 0-4, 100k frames in batches of 2,000. 3 x 5 = 15 runs, compared with
# thesis9's att_ppo_rn runs of the same seeds. Run folders have fixed names and skip_complete is on:
# rerunning the same command after an interruption skips the finished runs and continues the partial ones.
#   python scripts/train.py -m experiment=memory_sample hydra/launcher=local
# A second set ran the same cell on InvertedPendulum, Hopper and HalfCheetah by overriding env= on that command
# (docs/results/memory_sample/README.md).
total_frames: 100000
frames_per_batch: 2000
skip_complete: true
memory_sample: 1500
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every task at the same seeds
      seed: range(5)
      env: inverted_double_pendulum,pusher,reacher
      cell: att_ppo_rn
  sweep:
    dir: multirun/memory_sample
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/memory_sample${memory_sample}/seed${seed}
