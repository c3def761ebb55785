# @package _global_
# One update-to-data ratio of experiment=ratio_screen: 2000 frames per iteration, 10 epochs of 64-sample
# minibatches, so every ratio takes the same 320 gradient steps per iteration (ceil(2000 / 64) x 10) and
# 100,000 frames take 50 iterations. num_envs=8: 250 steps of each copy per batch.
frames_per_batch: 2000
num_envs: 8
optim:
  epochs: 10
# evaluations and checkpoints every 20,000 frames, as at 2,000 frames per iteration
eval_every: 10
checkpoint_every: 10
