# @package _global_
# att_ppo_raw_learned_ret with the terminal reserve of att_ppo_rn_learned_ret_terminal:
# reward normalisation off, 2,000 more memory transitions for the evicted ones of terminated episodes.
defaults:
  - att_ppo_raw_learned_ret
memory_terminal_capacity: 2000
