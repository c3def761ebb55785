# @package _global_
# The screening's design confirmed on the nine thesis9 tasks: att_ppo with the critic's
# beta learned and beta_ret calibrated to 8 effective successors (cells att_ppo_rn_learned_ret and
# att_ppo_raw_learned_ret: reward normalisation on and off), seeds 0-4, 100k frames in batches of 2,000,
# the app's default critic step (memory_sample=1500). 9 x 2 x 5 = 90 runs, set against thesis9's ppo runs
# of the same tasks, settings and seeds (its ppo code path computes what it did: docs/results/ip_spread).
# Run folders have fixed names and skip_complete is on: rerunning the same command after an interruption
# skips the finished runs and continues the partial ones from their last checkpoint.
#   python scripts/train.py -m experiment=temperature_confirm hydra/launcher=local
# With the memory's terminal reserve (cells att_ppo_{rn,raw}_learned_ret_terminal: 2,000 more
# transitions for evicted ones of terminated episodes), in folders of their own:
#   python scripts/train.py -m experiment=temperature_confirm cell=att_ppo_rn_learned_ret_terminal,att_ppo_raw_learned_ret_terminal hydra/launcher=local
# Pusher, Reacher and HalfCheetah never terminate: there the reserve stays empty and the runs are the same.
total_frames: 100000
frames_per_batch: 2000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every (task, setting) at the same seeds
      seed: range(5)
      env: inverted_double_pendulum,inverted_pendulum,pusher,reacher,hopper,half_cheetah,walker2d,ant,humanoid
      cell: att_ppo_rn_learned_ret,att_ppo_raw_learned_ret
  sweep:
    dir: multirun/temperature_confirm
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/${hydra.runtime.choices.cell}/seed${seed}
