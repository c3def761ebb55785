# @package _global_
# A cell of experiment=terminal_screen: att_ppo_rn_learned_ret with a terminal reserve in
# the memory: 2,000 more transitions (one batch) for those the 6,000-transition FIFO evicts whose episode
# ended in termination, so the critic still knows what falling looks like once the task is solved.
defaults:
  - att_ppo_rn_learned_ret
memory_terminal_capacity: 2000
