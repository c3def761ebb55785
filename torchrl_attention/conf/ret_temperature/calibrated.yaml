# attention-GAE's beta_ret chosen from the data at every estimate: one scalar, the geometric mean of the
# betas giving W''s rows effective_keys effective successors 1/sum(W'^2), over max_rows strided rows
# (docs/temperatures.md, design 4). A learned one is not offered: the solve carries no gradient.
_target_: torchrl_attention.temperature.CalibratedTemperature
effective_keys: 8
max_rows: 512
