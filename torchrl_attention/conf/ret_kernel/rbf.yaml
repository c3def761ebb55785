# attention-GAE's soft-transition kernel, the thesis's: softmax(beta_ret * exp(-beta_ker d^2)) (att_ppo).
# beta_ker: the top-level key (one number sets both kernels), or ret_kernel.beta_ker=0.3 for this one
_target_: torchrl_attention.kernel.RBFKernel
beta_ker: ${beta_ker}
