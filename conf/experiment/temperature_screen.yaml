# @package _global_
# Issue #25, item 2: the screening of the data-chosen temperatures (docs/temperatures.md): att_ppo with
# reward normalisation and the critic's beta learned, its kernel gaussian, or its beta calibrated to 64
# effective keys (cells att_ppo_rn_learned, att_ppo_rn_gaussian, att_ppo_rn_calibrated), or both
# temperatures calibrated (att_ppo_rn_calibrated_both: beta_ret to 8 effective successors besides),
# on InvertedDoublePendulum, InvertedPendulum, Pusher, Hopper and HalfCheetah, seeds 0-2, 100k frames in
# batches of 2,000, the app's default critic step (memory_sample=1500). 5 x 4 x 3 = 60 runs, compared with
# thesis9's att_ppo_rn and ppo_rn runs of the same seeds. Run folders have fixed names and skip_complete is
# on: rerunning the same command skips the finished runs and continues the partial ones.
#   python scripts/train.py -m experiment=temperature_screen hydra/launcher=local
# The failing corners of the temperature map on InvertedDoublePendulum (does a design recover?): the
# same preset with env and the two temperatures fixed, one command per corner (att_ppo_rn_calibrated_both
# uses neither temperature: its corner runs compute what its main runs do, so leave it out with cell=...):
#   python scripts/train.py -m experiment=temperature_screen env=inverted_double_pendulum beta_ret=10 beta_critic=3 \
#       cell=att_ppo_rn_learned,att_ppo_rn_gaussian,att_ppo_rn_calibrated hydra/launcher=local
#   (and beta_ret=30 beta_critic=30)
total_frames: 100000
frames_per_batch: 2000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every (task, design) at the same seeds
      seed: range(3)
      env: inverted_double_pendulum,inverted_pendulum,pusher,hopper,half_cheetah
      cell: att_ppo_rn_learned,att_ppo_rn_gaussian,att_ppo_rn_calibrated,att_ppo_rn_calibrated_both
  sweep:
    dir: multirun/temperature_screen
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/${hydra.runtime.choices.cell}_beta_ret${beta_ret}_beta_critic${beta_critic}/seed${seed}
