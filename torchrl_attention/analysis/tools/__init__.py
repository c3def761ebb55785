"""The analysis tools, one module each with a ``main(argv)``: ``python -m torchrl_attention.experiments <tool>``
(``bound_check``, ``toy_bias_variance``, ``toy_stitching``)."""
