# The attention critic's softmax temperature, fixed (the thesis's beta_critic): critic_temperature.beta=3
_target_: torchrl_attention.temperature.FixedTemperature
beta: 10.0
