# @package _global_
# Does a memory that keeps falls fix att_ppo on InvertedPendulum? The screening's design
# (att_ppo_rn_learned_ret: learned critic beta, calibrated beta_ret) with a 2,000-transition terminal reserve
# (cell att_ppo_rn_learned_ret_terminal), on InvertedPendulum and on the terminating tasks where it must not
# hurt (InvertedDoublePendulum, where attention helps, and Hopper), seeds 0-2, as temperature_screen: 100k
# frames in batches of 2,000, memory_sample=1500, reward normalisation on. 3 x 3 = 9 runs, compared with
# temperature_screen's att_ppo_rn_learned_ret runs (the same design without the reserve) and thesis9's ppo_rn.
# Pusher and HalfCheetah never terminate: there the reserve stays empty and the run is the same computation.
#   python scripts/train.py -m experiment=terminal_screen hydra/launcher=local
total_frames: 100000
frames_per_batch: 2000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost
      seed: range(3)
      env: inverted_pendulum,inverted_double_pendulum,hopper
      cell: att_ppo_rn_learned_ret_terminal
  sweep:
    dir: multirun/terminal_screen
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/${hydra.runtime.choices.cell}/seed${seed}
