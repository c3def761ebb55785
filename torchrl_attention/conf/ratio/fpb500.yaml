# @package _global_
# One update-to-data ratio of experiment=ratio_screen: 500 frames per iteration, 40 epochs of 64-sample
# minibatches, so every ratio takes the same 320 gradient steps per iteration (ceil(500 / 64) x 40) and
# 100,000 frames take 200 iterations. num_envs=4: 125 steps of each copy per batch.
frames_per_batch: 500
num_envs: 4
optim:
  epochs: 40
# evaluations and checkpoints every 20,000 frames, as at 2,000 frames per iteration
eval_every: 40
checkpoint_every: 40
