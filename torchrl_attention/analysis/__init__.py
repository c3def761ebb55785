"""The thesis's analyses: the rocks world (:mod:`.rocks`, section 6.1), stitching of
attention-return trees (:mod:`.stitching`), bias against variance (:mod:`.bias_variance`) and
Theorem 1's bias bound (:mod:`.bounds`).  The tools ``python -m torchrl_attention.experiments
toy_stitching | toy_bias_variance | bound_check`` (:mod:`.tools`) draw and print what these compute."""
