# @package _global_
# The screening of the data-chosen temperatures (docs/temperatures.md): att_ppo with
# reward normalisation and the critic's beta learned, its kernel gaussian, or its beta learned and beta_ret
# calibrated to 8 effective successors (cells att_ppo_rn_learned, att_ppo_rn_gaussian, att_ppo_rn_learned_ret),
# on InvertedDoublePendulum, InvertedPendulum, Pusher, Hopper and HalfCheetah, seeds 0-2, 100k frames in
# batches of 2,000, the app's default critic step (memory_sample=1500). 5 x 3 x 3 = 45 runs, compared with
# thesis9's att_ppo_rn and ppo_rn runs of the same seeds. Run folders have fixed names and skip_complete is
# on: rerunning the same command skips the finished runs and continues the partial ones.
#   python scripts/train.py -m experiment=temperature_screen hydra/launcher=local
# The failing corners of the temperature map on InvertedDoublePendulum (does a design recover?): the
# same preset with env and the two temperatures fixed, one command per corner (9 runs each), made when
# the temperatures were the top-level keys beta_ret and beta_critic:
#   python scripts/train.py -m experiment=temperature_screen env=inverted_double_pendulum beta_ret=10 beta_critic=3 hydra/launcher=local
#   python scripts/train.py -m experiment=temperature_screen env=inverted_double_pendulum beta_ret=30 beta_critic=30 hydra/launcher=local
# Today a corner is critic_temperature.beta=3.0 (where the learned beta starts, for att_ppo_rn_learned_ret)
# and ret_temperature.beta=10.0 (a fixed beta_ret: not att_ppo_rn_learned_ret's calibrated one, whose
# folder reads beta_ret100.0), one cell at a time; give them as floats and the folders are named as above.
# The per-query calibrated critic (cell att_ppo_rn_calibrated) was screened first and stopped: about 10x
# the cost of a run (docs/results/temperature_screen).
total_frames: 100000
frames_per_batch: 2000
skip_complete: true
hydra:
  sweeper:
    params:  # seed outermost: a sweep cut short has every (task, design) at the same seeds
      seed: range(3)
      env: inverted_double_pendulum,inverted_pendulum,pusher,hopper,half_cheetah
      cell: att_ppo_rn_learned,att_ppo_rn_gaussian,att_ppo_rn_learned_ret
  sweep:
    dir: multirun/temperature_screen
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/${hydra.runtime.choices.cell}_beta_ret${oc.select:ret_temperature.beta,100.0}_beta_critic${oc.select:critic_temperature.beta,10.0}/seed${seed}
