# attention-GAE's soft-transition temperature, fixed (the thesis's beta_ret): ret_temperature.beta=30
_target_: torchrl_attention.temperature.FixedTemperature
beta: 100.0
