"""The training app that ``scripts/train.py`` is assembled from (thesis Algorithm 1).

:mod:`.config` (the schema of ``torchrl_attention/conf/``, range checks), :mod:`.removed_keys` (the keys
the config groups replaced, refused in one line), :mod:`.variants`, :mod:`.envs` (environments, evaluation),
:mod:`.networks` (actor, MLP critic), :mod:`.agent` (:func:`~.agent.make_agent`: everything
built from a config), :mod:`.loop` (the estimate and optimise phases), :mod:`.reward_norm`,
:mod:`.obs_norm`, :mod:`.checkpointing`, :mod:`.resume` (what a continued run may change), :mod:`.metrics` (``metrics.csv``: its columns are an
interface), :mod:`.progress`, :mod:`.malloc` and :mod:`.machine` (``machine.json``: the machine a run ran on).
"""
