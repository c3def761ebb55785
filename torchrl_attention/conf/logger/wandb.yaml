backend: wandb
project: torchrl_attention
