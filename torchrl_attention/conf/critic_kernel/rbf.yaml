# The attention critic's kernel, the thesis's: logits beta * exp(-beta_ker d^2), in [0, beta].
# beta_ker: the top-level key (one number sets both kernels), or critic_kernel.beta_ker=0.3 for this one
_target_: torchrl_attention.kernel.RBFKernel
beta_ker: ${beta_ker}
