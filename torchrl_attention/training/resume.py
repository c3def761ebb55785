"""What a continued run may change: the config rules of ``resume=`` and ``skip_complete``.

A run continues from a checkpoint in two ways. ``resume=<checkpoint>`` starts a new run folder from
the checkpoint's config with this command's overrides (:func:`resumed_config`); ``skip_complete=true``
continues an interrupted run in its own folder (:func:`previous_attempt`, :func:`continued_config`)
and refuses a complete one trained with other settings (:func:`completed_run_conflict`).
Both take one rule (:func:`config_conflict`): every key must be the checkpoint's but the bookkeeping
keys (:data:`RESUMABLE_KEYS`), a larger ``total_frames``, and keys the checkpoint predates at their
old behaviour's value (:data:`ADDED_KEYS`). The checkpoints themselves are
:mod:`torchrl_attention.training.checkpointing`'s.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from torchrl.checkpoint import Checkpoint, resume_config

from torchrl_attention.training.checkpointing import CHECKPOINT_PREFIX, resolve_verified_checkpoint
from torchrl_attention.training.config import check_types, removed_keys_in
from torchrl_attention.training.metrics import read_metrics_csv

__all__ = ["ADDED_KEYS", "RESUMABLE_KEYS", "completed_run_conflict", "config_conflict", "continued_config",
           "previous_attempt", "resumed_config"]

#: Keys whose value may differ between a checkpoint's config and the run that continues it, by
#: ``resume=`` or by ``skip_complete`` in the run's own folder: bookkeeping that changes nothing a run
#: computes (where it reports, how often it saves, evaluates or prints, how many threads it uses).
#: ``total_frames`` may grow besides (a larger budget extends the run), never shrink. Every other key
#: (``tests/test_train_options.py`` shows that each one changes what a run computes, ``eval_episodes``
#: what it measures) must be the checkpoint's.
RESUMABLE_KEYS = ("resume", "skip_complete", "progress", "logger", "checkpoint_every", "eval_every", "threads")

#: Config groups whose options are ``# @package _global_`` (they set keys anywhere in the config):
#: on resume there is no saved value to check them against.
_GLOBAL_GROUPS = ("experiment", "cell", "ratio")

_ABSENT = "<absent>"

#: Keys added to the schema after runs were checkpointed, each with the value under which a run computes
#: what it did before the key existed (tested: the option's default path is the old computation). A
#: checkpoint whose config lacks one continues where the key has that value, and is refused otherwise.
ADDED_KEYS = {
    "memory_sample": None, "variant.critic.memory_sample": None,  # absent: the exact critic
    "memory_terminal_capacity": 0, "variant.memory_terminal_capacity": 0,
    "shadow_critic": False,
    "bisim.coeff": 0.0, "bisim.gamma": None, "bisim.reward_scale": 1.0,  # absent: no encoder objective
    "compile": False, "variant.critic.compile": False,  # absent: the eager step
}


def _lookup(tree: Any, key: str) -> Any:
    """The value at dotted ``key`` of a plain config container (list indices allowed), else ``_ABSENT``."""
    for part in key.split(".") if key else ():
        if isinstance(tree, Mapping) and part in tree:
            tree = tree[part]
        elif isinstance(tree, list) and part.isdigit() and int(part) < len(tree):
            tree = tree[int(part)]
        else:
            return _ABSENT
    return tree


def _resolved(cfg: DictConfig, key: str, raw: Any) -> Any:
    """``key``'s value in ``cfg`` with its interpolations resolved (``raw`` when they cannot be)."""
    if raw is _ABSENT or raw == _ABSENT:
        return _ABSENT
    try:
        value = OmegaConf.select(cfg, key, throw_on_resolution_failure=True)
    except Exception:  # an interpolation that does not resolve here: compare as written
        return raw
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def config_conflict(saved: Mapping | DictConfig, current: DictConfig, keys: list[str] | None = None) -> str | None:
    """The first key a run continued from a checkpoint of ``saved`` cannot take from ``current``.

    The one rule of ``resume=`` (:func:`resumed_config`, over the keys its command gives) and of
    ``skip_complete`` (:func:`continued_config`, over the whole config): a key conflicts when its value
    differs, unless it is one of :data:`RESUMABLE_KEYS`, or ``total_frames`` grown, or one of
    :data:`ADDED_KEYS` that the checkpoint predates, at its old behaviour's value. Values are compared
    as written, then resolved (``variant.critic.beta=10`` is ``${beta_critic}`` where that is 10).
    Within a mapping ``name`` comes first, then the keys in sorted order (``variant=ppo`` against
    att_ppo reports ``variant.name``).

    Args:
        saved: the checkpoint's config (its ``config`` component).
        current: the config this invocation composed.
        keys (list of str, optional): the dotted keys to compare (default: all).

    Returns:
        ``"<key>=<saved value> there, <current value> here"``, or ``None`` when nothing conflicts.

    Examples:
        >>> saved = {"seed": 0, "total_frames": 800, "progress": "auto", "env": {"name": "Hopper-v5"}}
        >>> config_conflict(saved, OmegaConf.create({**saved, "total_frames": 1600, "progress": "none"}))
        >>> config_conflict(saved, OmegaConf.create({**saved, "total_frames": 400}))
        'total_frames=800 there, 400 here'
        >>> config_conflict(saved, OmegaConf.create({**saved, "seed": 1, "env": {"name": "Ant-v5"}}), ["env"])
        "env.name='Hopper-v5' there, 'Ant-v5' here"
        >>> config_conflict(saved, OmegaConf.create({**saved, "memory_terminal_capacity": 0}))  # predates the key
        >>> config_conflict(saved, OmegaConf.create({**saved, "memory_terminal_capacity": 2000}))
        "memory_terminal_capacity='<absent>' there, 2000 here"
    """
    saved_cfg = saved if isinstance(saved, DictConfig) else OmegaConf.create(saved)
    saved_tree = OmegaConf.to_container(saved_cfg, resolve=False)
    current_tree = OmegaConf.to_container(current, resolve=False)

    def first(theirs: Any, ours: Any, key: str) -> str | None:
        if any(key == k or key.startswith(f"{k}.") for k in RESUMABLE_KEYS):
            return None
        if isinstance(theirs, Mapping) and isinstance(ours, Mapping):
            names = sorted(set(theirs) | set(ours), key=lambda n: (n != "name", str(n)))
            for name in names:
                dotted = f"{key}.{name}" if key else str(name)
                found = first(theirs.get(name, _ABSENT), ours.get(name, _ABSENT), dotted)
                if found is not None:
                    return found
            return None
        if theirs == ours:
            return None
        theirs, ours = _resolved(saved_cfg, key, theirs), _resolved(current, key, ours)
        if theirs == _ABSENT and key in ADDED_KEYS and ours == ADDED_KEYS[key] and type(ours) is type(ADDED_KEYS[key]):
            return None  # a key the checkpoint predates, at the value that computes what it computed
        grown = key == "total_frames" and isinstance(ours, int) and isinstance(theirs, int) and ours > theirs
        if theirs == ours or grown:
            return None
        return f"{key}={theirs!r} there, {ours!r} here"

    for key in [""] if keys is None else keys:
        found = first(_lookup(saved_tree, key), _lookup(current_tree, key), key)
        if found is not None:
            return found
    return None


def _given_keys(overrides: list[str]) -> list[str]:
    """The config keys a command's task overrides set: ``a.b=1`` sets ``a.b``, ``env=hopper`` the group ``env``."""
    keys = []
    for override in overrides:
        key = override.partition("=")[0].lstrip("+~")
        group = key.split("/")[0].split("@")[0]
        if group == "hydra":  # where and how Hydra runs the job, not the run's config
            continue
        if group in _GLOBAL_GROUPS:
            raise ValueError(f"the group override {override!r} sets keys across the config and cannot be checked "
                             "against the checkpoint's; a resumed run keeps the checkpoint's config: leave it out")
        keys.append(group if "/" in key or "@" in key else key)
    return keys


def resumed_config(cfg: DictConfig, resume: str | Path, run_dir: str | Path, *,
                   overrides: list[str] | None = None) -> DictConfig:
    """The config of a resumed run: the checkpoint's, with what this command gives that may change.

    The keys this command gives (``key=value`` overrides; a group override such as ``env=hopper``
    gives its whole group, ``env``) must have the checkpoint's values but for
    :data:`RESUMABLE_KEYS` and a larger ``total_frames`` (:func:`config_conflict`); those are
    applied, from this invocation's composed config (``logger=none`` too). A conflicting key is
    refused, never ignored. The effective config replaces the run directory's
    ``.hydra/config.yaml``, so the run folder always says what was run.

    Args:
        cfg (DictConfig): the config composed for this invocation.
        resume: the checkpoint (or a ``checkpoints/`` folder: its latest complete one).
        run_dir: this run's Hydra directory.

    Keyword Args:
        overrides (list of str, optional): this command's overrides (default: the Hydra run's
            task overrides; none outside a Hydra app).

    Returns:
        The config to run, with ``resume`` set to the resolved checkpoint path.

    Raises:
        ValueError: the checkpoint fails :func:`verify_checkpoint` (the message names the file);
            a key given conflicts with the checkpoint's (one line naming the key and both values);
            an ``experiment=`` or ``cell=`` override.
        FileNotFoundError: no checkpoint at ``resume``.
    """
    from hydra.core.hydra_config import HydraConfig

    path = resolve_verified_checkpoint(resume)
    if overrides is None:
        try:
            overrides = list(HydraConfig.get().overrides.task)
        except ValueError:
            overrides = []
    keys = _given_keys(overrides)
    saved = Checkpoint.read_component(path, "config", default=None)
    _refuse_removed_keys(saved, path)
    out = resume_config(cfg, path, overrides=[])  # the saved config (this one, with a warning, if none)
    if saved is not None:
        conflict = config_conflict(saved, cfg, keys)
        if conflict is not None:
            raise ValueError(f"checkpoint {path} is of another run ({conflict}); on resume only "
                             f"{', '.join(RESUMABLE_KEYS)} and a larger total_frames may change")
        given = OmegaConf.to_container(cfg, resolve=False)
        for key in keys:
            value = _lookup(given, key)
            if value is _ABSENT:  # ~key
                parent, _, name = key.rpartition(".")
                node = OmegaConf.select(out, parent) if parent else out
                if OmegaConf.is_dict(node) and name in node:
                    del node[name]
            else:
                OmegaConf.update(out, key, value, merge=False, force_add=True)
    check_types(out)  # the saved config and this run's overrides, against the schema's types
    out.resume = str(path)
    hydra_dir = Path(run_dir) / ".hydra"
    if hydra_dir.is_dir():
        OmegaConf.save(out, hydra_dir / "config.yaml")
    return out


def _refuse_removed_keys(saved, path) -> None:
    """A checkpoint whose config holds a removed key (the temperatures before they were config groups)
    continues only with the version that wrote it: one line naming the key and what replaced it."""
    removed = None if saved is None else removed_keys_in(saved)
    if removed is not None:
        raise ValueError(f"checkpoint {path} was written by an older version ({removed}); continue it with "
                         "the version that wrote it")


# --------------------------------------------------------------------------- skip_complete

def previous_attempt(run_dir: str | Path, iterations: int) -> tuple[bool, Path | None]:
    """What an earlier attempt of a run left in its own folder (``skip_complete=true``).

    Args:
        run_dir (str or Path): the run directory.
        iterations (int): the run's number of iterations (``total_frames // frames_per_batch``).

    Returns:
        ``(complete, checkpoints)``: ``complete`` is true when ``run_dir`` holds ``final_eval.json``
        and a ``metrics.csv`` with at least ``iterations`` rows; ``checkpoints`` is
        ``<run_dir>/checkpoints`` when it holds a complete checkpoint (``checkpoint-<n>``), else ``None``.
        Nothing in the folder is modified.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     _ = (Path(tmp) / "metrics.csv").write_text("iteration,frames\\n1,200\\n2,400\\n")
        ...     _ = (Path(tmp) / "final_eval.json").write_text("{}")
        ...     print(previous_attempt(tmp, 2), previous_attempt(tmp, 3))
        (True, None) (False, None)
    """
    run_dir = Path(run_dir)
    complete = False
    if (run_dir / "final_eval.json").is_file() and (run_dir / "metrics.csv").is_file():
        columns, _ = read_metrics_csv(run_dir / "metrics.csv")
        complete = "frames" in columns and columns["frames"].size >= iterations
    folder = run_dir / "checkpoints"
    saved = folder.is_dir() and any(p.is_dir() and p.name.startswith(f"{CHECKPOINT_PREFIX}-") for p in folder.iterdir())
    return complete, folder if saved else None


def continued_config(cfg: DictConfig, checkpoints: str | Path) -> DictConfig:
    """The config that continues an interrupted run in its own folder (``skip_complete=true``).

    Unlike :func:`resumed_config` (another folder, the checkpoint's config with this command's
    overrides), the run's own folder holds the checkpoint: this invocation's config is the run's,
    and it must be the checkpoint's, every key of it, by the rule of ``resume=``
    (:func:`config_conflict`: but for :data:`RESUMABLE_KEYS` and a larger ``total_frames``), so a
    folder is never continued with another run's settings.

    Args:
        cfg (DictConfig): the config composed for this invocation.
        checkpoints (str or Path): the run folder's ``checkpoints/`` (its latest complete
            checkpoint is used).

    Returns:
        A copy of ``cfg`` with ``resume`` set to that checkpoint.

    Raises:
        ValueError: the checkpoint fails :func:`verify_checkpoint`, or its config conflicts with
            ``cfg`` (the message names the first key that does, with both values).
    """
    path = resolve_verified_checkpoint(checkpoints)
    saved = Checkpoint.read_component(path, "config", default=None)
    _refuse_removed_keys(saved, path)
    conflict = config_conflict(saved, cfg) if saved is not None else None
    if conflict is not None:
        raise ValueError(f"its checkpoint {path} is of another run ({conflict}); "
                         "remove the folder to start over, or set skip_complete=false")
    out = cfg.copy()
    out.resume = str(path)
    return out


def completed_run_conflict(cfg: DictConfig, run_dir: str | Path, checkpoints: str | Path | None) -> str | None:
    """Whether the complete run that ``skip_complete`` is about to skip was trained with this invocation's
    settings: the first key its latest checkpoint's config takes otherwise (:func:`config_conflict`).

    Hydra writes the folder's ``.hydra/config.yaml`` (and ``overrides.yaml``) for every job it launches,
    before the run can look, so a sweep rerun with other settings over finished runs would leave each
    folder naming settings it was not trained with. Where a key conflicts, ``config.yaml`` is put back
    to the run's own config (its checkpoint's), and the caller refuses the folder.

    Args:
        cfg (DictConfig): the config composed for this invocation.
        run_dir (str or Path): the run directory.
        checkpoints (str, Path or None): its ``checkpoints/`` (:func:`previous_attempt`); None: the run
            kept no checkpoint, and nothing can be told.

    Returns:
        ``"<key>=<the run's value> there, <this invocation's> here"``, or None (nothing conflicts, or no
        checkpoint, or one without a config, or one written by a version whose keys were removed since).

    Raises:
        ValueError: the latest checkpoint fails :func:`verify_checkpoint`.
    """
    if checkpoints is None:
        return None
    saved = Checkpoint.read_component(resolve_verified_checkpoint(checkpoints), "config", default=None)
    if saved is None or removed_keys_in(saved) is not None:  # another version's keys: no key-by-key rule
        return None
    conflict = config_conflict(saved, cfg)
    hydra_file = Path(run_dir) / ".hydra" / "config.yaml"
    if conflict is not None and hydra_file.is_file():  # in the composed order (the checkpoint's is sorted)
        OmegaConf.save(OmegaConf.create(_ordered_like(saved, OmegaConf.to_container(cfg, resolve=False))), hydra_file)
    return conflict


def _ordered_like(tree: Any, like: Any) -> Any:
    """``tree`` with each mapping's keys in the order ``like`` has them (keys ``like`` lacks last, as they come).

    Examples:
        >>> _ordered_like({"a": 1, "b": {"x": 1, "y": 2}, "c": 3}, {"b": {"y": 0, "x": 0}, "a": 0})
        {'b': {'y': 2, 'x': 1}, 'a': 1, 'c': 3}
    """
    if not isinstance(tree, Mapping):
        return tree
    like = like if isinstance(like, Mapping) else {}
    names = [k for k in like if k in tree] + [k for k in tree if k not in like]
    return {k: _ordered_like(tree[k], like.get(k)) for k in names}
