# The attention critic's temperature learned: beta = exp(log_beta), a critic parameter initialised at
# log(beta) and trained by the critic loss (docs/temperatures.md, design 1): critic_temperature.beta=3
_target_: torchrl_attention.temperature.LearnedTemperature
beta: 10.0
