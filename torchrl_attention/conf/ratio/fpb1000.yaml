# @package _global_
# One update-to-data ratio of experiment=ratio_screen: 1000 frames per iteration, 20 epochs of 64-sample
# minibatches, so every ratio takes the same 320 gradient steps per iteration (ceil(1000 / 64) x 20) and
# 100,000 frames take 100 iterations. num_envs=8: 125 steps of each copy per batch.
frames_per_batch: 1000
num_envs: 8
optim:
  epochs: 20
# evaluations and checkpoints every 20,000 frames, as at 2,000 frames per iteration
eval_every: 20
checkpoint_every: 20
