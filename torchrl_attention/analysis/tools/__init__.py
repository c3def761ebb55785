"""The analysis tools (the thesis's rocks world, bias/variance experiment and bias bound), one module each with a ``main(argv)``: ``python -m torchrl_attention.analysis <tool>``."""

#: the subcommands of ``python -m torchrl_attention.analysis``, one module each
TOOLS = ('bound_check', 'toy_bias_variance', 'toy_stitching')
