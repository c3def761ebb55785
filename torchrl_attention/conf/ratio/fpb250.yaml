# @package _global_
# One update-to-data ratio of experiment=ratio_screen: 250 frames per iteration, 80 epochs of 64-sample
# minibatches, so every ratio takes the same 320 gradient steps per iteration (ceil(250 / 64) x 80) and
# 100,000 frames take 400 iterations. num_envs=2: 125 steps of each copy per batch.
frames_per_batch: 250
num_envs: 2
optim:
  epochs: 80
# evaluations and checkpoints every 20,000 frames, as at 2,000 frames per iteration
eval_every: 80
checkpoint_every: 80
