# attention-GAE's soft-transition kernel gaussian: softmax(-beta_ret * beta_ker * d^2), no cap on its
# sharpness (att_ppo). beta_ker: the top-level key, or ret_kernel.beta_ker=0.3
_target_: torchrl_attention.kernel.GaussianKernel
beta_ker: ${beta_ker}
