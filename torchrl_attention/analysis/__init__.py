"""The thesis's analyses: the rocks world (:mod:`.rocks`, section 6.1), stitching of
attention-return trees (:mod:`.stitching`), bias against variance (:mod:`.bias_variance`) and
Theorem 1's bias bound (:mod:`.bounds`).  ``scripts/toy_*.py`` and ``scripts/bound_check.py``
draw and print what these compute."""
