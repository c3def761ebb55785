# @package _global_
# The temperature map (docs/results/temperatures): att_ppo with reward normalisation (cell att_ppo_rn) on
# InvertedDoublePendulum, its two softmax temperatures crossed: beta_ret (attention-GAE's soft
# transitions) in {10, 30, 100, 300, 1000} x beta_critic (the attention critic) in {3, 10, 30},
# seeds 0-2, 100k frames in batches of 2,000. 5 x 3 x 3 = 45 runs. Both are the fixed temperatures'
# beta (ret_temperature.beta, critic_temperature.beta; conf/ret_temperature/, conf/critic_temperature/).
# The committed runs were made when these were the top-level keys beta_ret and beta_critic.
# Run folders have fixed names and skip_complete is on: rerunning the same command after an
# interruption skips the finished runs and continues the partial ones from their last checkpoint.
#   python scripts/train.py -m experiment=temperatures hydra/launcher=local
# Drawn as a heat map of AUC, with the ppo baseline's AUC in its caption:
#   python scripts/plot_temperatures.py multirun/temperatures --baseline-runs multirun/thesis9
total_frames: 100000
frames_per_batch: 2000
memory_sample: null  # the exact critic (the whole memory), as this preset's committed runs were made
skip_complete: true
hydra:
  sweeper:
    params:  # env and cell are one-value axes: cell is an optional group, which a preset's defaults cannot override
      # seed is the outermost axis (the basic sweeper runs the product in this order): a sweep cut short
      # has seed 0 of all 15 cells before it starts on seed 1, so a partial map covers the whole grid
      seed: range(3)
      env: inverted_double_pendulum
      cell: att_ppo_rn
      ret_temperature.beta: 10.0,30.0,100.0,300.0,1000.0   # floats: the folders read beta_ret10.0 (as the committed runs')
      critic_temperature.beta: 3.0,10.0,30.0
  sweep:
    dir: multirun/temperatures
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/beta_ret${ret_temperature.beta}_beta_critic${critic_temperature.beta}/seed${seed}
