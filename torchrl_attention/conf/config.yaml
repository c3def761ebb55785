# Attention-Augmented PPO training (scripts/train.py). Override any key on the command line:
#   python scripts/train.py env=hopper variant=ppo seed=3 total_frames=50000
# Every key, its type and its default (the thesis protocol; standard MuJoCo PPO / SB3 / CleanRL
# otherwise) are the schema's: torchrl_attention/training/config.py, TrainConfig, registered as
# train_schema. `python scripts/train.py --cfg job` prints them all. This file picks the groups.
defaults:
  - train_schema
  - env: inverted_pendulum
  - variant: att_ppo
  - critic_temperature: fixed   # conf/critic_temperature/: fixed | learned | calibrated (attention critic)
  - ret_temperature: fixed      # conf/ret_temperature/: fixed | calibrated (attention-GAE, att_ppo)
  - critic_kernel: rbf          # conf/critic_kernel/: rbf | gaussian (attention critic)
  - ret_kernel: rbf             # conf/ret_kernel/: rbf | gaussian (attention-GAE's soft transitions, att_ppo)
  - logger: csv
  - _self_
  - optional experiment: null
  - optional cell: null    # conf/cell/: a (variant, reward_norm) pair, one axis of experiment=thesis9
  - optional ratio: null   # conf/ratio/: frames per iteration with epochs for equal steps (experiment=ratio_screen)

hydra:
  run:
    dir: outputs/${env.name}/${variant.name}/seed${seed}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${env.name}/${variant.name}/seed${seed}
  job:
    name: train       # the run folder's train.log, as when the app was scripts/train.py
    chdir: false
  callbacks:
    failed_jobs:           # end of a multirun: list the jobs that left failed.json, exit status 1
      _target_: torchrl_attention.experiments.failures.FailedJobsReport
