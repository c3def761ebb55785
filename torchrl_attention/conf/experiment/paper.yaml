# @package _global_
# The thesis protocol (section 5): 9 MuJoCo tasks x 30 seeds x {ppo, att_critic, att_ppo}, 100k frames in
# batches of 2,000, each with reward normalisation off and on (the thesis does not say which its PPO used;
# with it on, plain PPO is the strong baseline). 9 x 3 x 30 x 2 = 1,620 runs.
#   python scripts/train.py -m experiment=paper hydra/launcher=slurm     # a Slurm cluster
#   python scripts/train.py -m experiment=paper hydra/launcher=local     # a many-core box
total_frames: 100000
frames_per_batch: 2000
hydra:
  sweeper:
    params:
      env: inverted_pendulum,inverted_double_pendulum,hopper,half_cheetah,walker2d,reacher,pusher,ant,humanoid
      variant: ppo,att_critic,att_ppo
      reward_norm: false,true
      seed: range(30)
  sweep:
    dir: multirun/paper/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${env.name}/rn${reward_norm}/${variant.name}/seed${seed}
