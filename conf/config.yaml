# Attention-Augmented PPO training (scripts/train.py). Thesis protocol defaults;
# standard MuJoCo PPO (SB3 / CleanRL) otherwise. Override any key on the command line:
#   python scripts/train.py env=hopper variant=ppo seed=3 total_frames=50000
defaults:
  - env: inverted_pendulum
  - variant: att_ppo
  - logger: csv
  - _self_
  - optional experiment: null

seed: 0
device: cpu
threads: 1                 # torch intra-op threads (one per sweep job)

# budget (thesis 5.2)
total_frames: 100000
frames_per_batch: 2000
num_envs: 8                # vectorised copies per collector step (frames_per_batch % num_envs == 0)

# returns
gamma: 0.99
lmbda: 0.95
reward_norm: false         # divide rewards by a running std of the discounted return (CleanRL / Tianshou)

# attention (used by att_critic / att_ppo; thesis 5.3). Top level, so a sweep over all variants can set them.
memory_capacity: 6000      # transitions the attention memory keeps (>= frames_per_batch)
beta_critic: 10.0          # softmax temperature of the attention critic
beta_ret: 100.0            # softmax temperature of attention-GAE's soft transitions
beta_ker: 1.0              # RBF kernel inverse width

obs_norm_warmup: 1000      # frames of random actions that fix (then freeze) the observation statistics
obs_norm: frozen           # frozen (after the warm-up, in the env) | running (updated every iteration, raw obs stored)
obs_clip: null             # clamp normalised observations to [-obs_clip, obs_clip] (null: no clamp)

network:
  num_cells: [64, 64]      # actor and MLP critic hidden layers (tanh)

optim:
  lr: 3.0e-4
  eps: 1.0e-5
  max_grad_norm: 0.5
  clip_grad: per_module    # per_module: actor and critic each clipped to max_grad_norm (Algorithm 1) | joint: all together
  epochs: 10
  minibatch_size: 64

loss:
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  critic_coeff: 0.5
  loss_critic_type: l2
  normalize_advantage: true

# evaluation: deterministic (mean action) episodes on a separate env copy
eval_every: 10             # iterations between evaluations; 0 = only the final one
eval_episodes: 5

# checkpoint / resume
checkpoint_every: 10       # iterations between checkpoints; 0 = never (a final one is still written)
resume: null               # path of a checkpoint (or of a run's checkpoints/ folder) to continue from

progress: auto             # auto (bar on a terminal, lines otherwise) | bar | lines | none

hydra:
  run:
    dir: outputs/${env.name}/${variant.name}/seed${seed}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${env.name}/${variant.name}/seed${seed}
  job:
    chdir: false
  callbacks:
    failed_jobs:           # end of a multirun: list the jobs that left failed.json, exit status 1
      _target_: torchrl_attention.experiments.run_folders.FailedJobsReport
