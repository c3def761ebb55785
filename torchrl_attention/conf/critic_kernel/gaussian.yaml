# The attention critic's kernel gaussian: logits -beta * beta_ker * d^2, the softmax's sharpness not capped
# by beta (docs/temperatures.md, design 2). beta_ker: the top-level key, or critic_kernel.beta_ker=0.3
_target_: torchrl_attention.kernel.GaussianKernel
beta_ker: ${beta_ker}
