# The attention critic's temperature calibrated per query: each query's effective number of keys
# 1/sum(w^2) is effective_keys (bisection, no gradient; docs/temperatures.md, design 3). Not with compile.
_target_: torchrl_attention.temperature.CalibratedTemperature
effective_keys: 64
