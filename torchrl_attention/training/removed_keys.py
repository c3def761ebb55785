"""The training config's removed keys: each with what sets the same thing now, and the one line that refuses them.

The temperatures and the kernels were keys (``beta_critic=3``, ``variant.critic.beta_ker``) before they
became config groups (docs/temperatures.md). A command, a config file or a checkpoint that still has one is
refused in one line, ``<key> was removed: set <new key> instead``: on the command line by the app before
Hydra reads it; in a config file, at the top level, from the error Hydra raises while composing it (the
schema has no such key: :func:`removed_key_in_error`), nested (``variant.critic.beta``: the variant's
``critic`` takes any key) by :func:`~torchrl_attention.training.config.validate_config`; in a checkpoint's
config on resume.
"""
from __future__ import annotations

from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import ConfigKeyError

__all__ = ["REMOVED_KEYS", "removed_key", "removed_key_in_error", "removed_keys_in"]

#: Keys that were removed, each with what sets the same thing now: a command, a config file or a
#: checkpoint that has one is refused with that line.
REMOVED_KEYS = {
    "beta_critic": "critic_temperature.beta",
    "learn_beta_critic": "critic_temperature=learned",
    "critic_target_keys": "critic_temperature=calibrated critic_temperature.effective_keys=N",
    "beta_ret": "ret_temperature.beta",
    "ret_target_keys": "ret_temperature=calibrated ret_temperature.effective_keys=N",
    "variant.critic.beta": "critic_temperature.beta",
    "variant.critic.learn_beta": "critic_temperature=learned",
    "variant.critic.target_keys": "critic_temperature=calibrated critic_temperature.effective_keys=N",
    "variant.estimator.beta_ret": "ret_temperature.beta",
    "variant.estimator.target_keys": "ret_temperature=calibrated ret_temperature.effective_keys=N",
    "variant.critic.beta_ker": "critic_kernel.beta_ker",
    "variant.estimator.beta_ker": "ret_kernel.beta_ker",
}


def removed_key(key: str) -> str | None:
    """The one-line refusal of a removed key (:data:`REMOVED_KEYS`), or ``None`` for any other key.

    Args:
        key: a dotted config key, or a command-line override (``beta_critic=3``, ``+beta_ret=30``).

    Returns:
        ``"<key> was removed: set <new key> instead"``, or ``None``.

    Examples:
        >>> removed_key("beta_critic=3")
        'beta_critic was removed: set critic_temperature.beta instead'
        >>> removed_key("seed=3") is None
        True
    """
    name = key.lstrip("~+").split("=", 1)[0]
    new = REMOVED_KEYS.get(name)
    return None if new is None else f"{name} was removed: set {new} instead"


def removed_keys_in(cfg: Any) -> str | None:
    """The refusal of the first removed key (:func:`removed_key`) that a config holds, or ``None``.

    Args:
        cfg: a config (a run's or a checkpoint's), a ``DictConfig`` or a plain mapping.

    Returns:
        The line, or ``None`` when it holds none.

    Examples:
        >>> removed_keys_in({"seed": 0, "variant": {"critic": {"learn_beta": True}}})
        'variant.critic.learn_beta was removed: set critic_temperature=learned instead'
    """
    tree = OmegaConf.create(cfg) if not OmegaConf.is_config(cfg) else cfg
    for key in REMOVED_KEYS:
        if OmegaConf.select(tree, key, default=_MISSING_KEY, throw_on_missing=False) is not _MISSING_KEY:
            return removed_key(key)
    return None


_MISSING_KEY = object()


def removed_key_in_error(error: BaseException) -> str | None:
    """The refusal (:func:`removed_key`) of the removed key that an error is about, or ``None``.

    Composing a config file that sets a removed top-level key fails: the schema has no such key, and
    Hydra raises an error caused by omegaconf's ``ConfigKeyError`` naming it (``Key 'beta_critic' not in
    'TrainConfig'``). This reads that key from the error or the errors it was raised from.

    Args:
        error: an exception, as raised while composing a config (Hydra's ``ConfigCompositionException``).

    Returns:
        The line, or ``None`` when no ``ConfigKeyError`` in the chain names a removed key.

    Examples:
        >>> from omegaconf import OmegaConf
        >>> schema = OmegaConf.create({"seed": 0})
        >>> OmegaConf.set_struct(schema, True)  # as the schema is: no key but its own
        >>> try:
        ...     schema.merge_with({"beta_critic": 3})
        ... except Exception as err:
        ...     print(removed_key_in_error(err))
        beta_critic was removed: set critic_temperature.beta instead
        >>> removed_key_in_error(ValueError("seed=-1 must be an int >= 0")) is None
        True
    """
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, ConfigKeyError) and error.full_key:
            refusal = removed_key(error.full_key)
            if refusal is not None:
                return refusal
        error = error.__cause__ or error.__context__
    return None
