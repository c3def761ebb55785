"""Checkpoint and resume a training run with :mod:`torchrl.checkpoint`.

A checkpoint is a ``torchrl.checkpoint`` directory (a JSON manifest plus one
folder per component, tensors stored as TensorDict memmaps; loading never
unpickles: ``StateDictCheckpointAdapter`` reads tensors and a JSON schema, the
``torch`` payload format is not used). Its components:

===================  ==========================================================
``actor``            policy network (and its log-std)
``critic``           MLP critic, or the attention critic's encoder
``optimizer``        Adam state
``memory``           the attention memory (attention variants)
``obs_norm``         frozen observation-normalisation statistics (train and eval env)
``reward_scaler``    running return statistics (when ``reward_norm``)
``recent_batches``   the last collected batches (when ``reuse.batches`` > 0)
``environments``     the simulator state of every environment copy (see
                     :class:`EnvironmentState`) and the collector's carried step
``rng``              Python, NumPy and torch global generators
``run_state``        iteration and frame count
``metrics``          the ``metrics.csv`` rows written so far
``config``           the run's (unresolved) config, the base of ``resume=``
===================  ==========================================================

With the environments' simulator state, a run stopped after iteration ``k``
and resumed continues the very same trajectories: its ``metrics.csv`` learning
columns equal an uninterrupted run's (``tests/test_train.py`` checks it).

**Integrity.** The manifest's ``metadata.integrity`` records the size and
SHA-256 of every file of the checkpoint (``manifest.json`` aside), and a restore
verifies them all before loading anything: a truncated or altered file is
refused with one line naming it (:func:`verify_checkpoint`), never loaded as
zeros. A save is written to a hidden ``.checkpoint-<n>.partial-<id>`` folder,
its files flushed to disk, and renamed to ``checkpoint-<n>`` only when complete
(:func:`save_checkpoint`): a process killed mid-save leaves the previous
checkpoint as it was and no ``checkpoint-<n>`` folder, so ``resume=<run>/checkpoints``
picks the last complete one. The next save in that folder removes the leftovers.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import uuid
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torchrl.checkpoint import (
    Checkpoint,
    CheckpointError,
    CheckpointRotation,
    GlobalRNGState,
    RunCheckpointer,
    resolve_checkpoint_path,
)

__all__ = ["CHECKPOINT_PREFIX", "EnvironmentState", "TrainingCheckpoint", "resolve_verified_checkpoint",
           "save_checkpoint", "verify_checkpoint"]

log = logging.getLogger(__name__)

# Derived simulator quantities that gymnasium's MuJoCo tasks read *before* the
# next physics step (Ant's and Reacher's body positions, Humanoid's centre of
# mass): mj_setState restores only the integration state, so these are put
# back as they were when the checkpoint was taken.
_DERIVED = ("xpos", "xquat", "xipos", "ximat", "xmat", "site_xpos", "cfrc_ext", "cinert",
            "cvel", "qfrc_actuator", "sensordata", "subtree_com")


def _sub_envs(env: Any) -> list:
    """The gymnasium environments inside a TorchRL env over a SyncVectorEnv."""
    base = env.base_env if hasattr(env, "base_env") else env
    vec = base._env
    return list(vec.envs)


def _time_limit(gym_env: Any) -> Any:
    wrapper = gym_env
    while wrapper is not None:
        if hasattr(wrapper, "_elapsed_steps"):
            return wrapper
        wrapper = getattr(wrapper, "env", None)
    return None


class EnvironmentState:
    """The exact state of a collector's MuJoCo environment copies, as a state dict.

    For every copy: MuJoCo's full integration state (``mj_getState`` with
    ``mjSTATE_INTEGRATION``: time, positions, velocities, actuator state,
    warm start, controls, ...), the derived quantities the tasks read before a
    step, the time-limit counter, and the copy's NumPy generator (its resets).
    For the collector: the carried tensordict of the next step (current
    normalised observation, step counter, running episode return, flags).

    Args:
        env: the training environment (``agent.env``), over a gymnasium
            ``SyncVectorEnv`` of MuJoCo tasks.
        collector: the ``Collector`` stepping it.
    """

    def __init__(self, env: Any, collector: Any) -> None:
        self.env = env
        self.collector = collector

    def state_dict(self) -> dict[str, Any]:
        """Tensors and JSON strings only (loadable without unpickling)."""
        copies = []
        for gym_env in _sub_envs(self.env):
            sim = gym_env.unwrapped
            spec = mujoco.mjtState.mjSTATE_INTEGRATION
            state = np.empty(mujoco.mj_stateSize(sim.model, spec), dtype=np.float64)
            mujoco.mj_getState(sim.model, sim.data, state, spec)
            limit = _time_limit(gym_env)
            copies.append({
                "integration": torch.from_numpy(state),
                "derived": {name: torch.from_numpy(np.array(getattr(sim.data, name), copy=True))
                            for name in _DERIVED if hasattr(sim.data, name)},
                "elapsed_steps": torch.tensor(
                    -1 if limit is None or limit._elapsed_steps is None else limit._elapsed_steps
                ),
                "np_random": json.dumps(sim.np_random.bit_generator.state),
            })
        carrier = self.collector._carrier.exclude("collector").to_dict()
        return {"copies": copies, "carrier": carrier}

    def load_state_dict(self, state_dict: Mapping[str, Any]) -> None:
        """Put every copy and the collector's carried step back as saved."""
        sub_envs = _sub_envs(self.env)
        copies = state_dict["copies"]
        if len(copies) != len(sub_envs):
            raise ValueError(
                f"the checkpoint holds {len(copies)} environment copies, this run has {len(sub_envs)}"
            )
        for gym_env, saved in zip(sub_envs, copies):
            sim = gym_env.unwrapped
            spec = mujoco.mjtState.mjSTATE_INTEGRATION
            mujoco.mj_setState(sim.model, sim.data, saved["integration"].numpy().astype(np.float64), spec)
            for name, value in saved["derived"].items():
                getattr(sim.data, name)[...] = value.numpy()
            limit = _time_limit(gym_env)
            steps = int(saved["elapsed_steps"])
            if limit is not None:
                limit._elapsed_steps = None if steps < 0 else steps
            sim.np_random.bit_generator.state = json.loads(saved["np_random"])
        carrier = TensorDict.from_dict(dict(state_dict["carrier"]), batch_size=self.collector._carrier.batch_size)
        self.collector._carrier.update(carrier.to(self.collector._carrier.device))


# --------------------------------------------------------------------------- integrity

_MANIFEST = "manifest.json"
CHECKPOINT_PREFIX = "checkpoint"  # checkpoint folders are <CHECKPOINT_PREFIX>-<iteration, 12 digits>


def _digest(path: Path) -> dict[str, Any]:
    """Size and SHA-256 of one file, after flushing it to disk (``fsync``)."""
    sha = hashlib.sha256()
    size = 0
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            sha.update(block)
            size += len(block)
        os.fsync(file.fileno())
    return {"size": size, "sha256": sha.hexdigest()}


def _checkpoint_files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*")
                  if p.is_file() and p.relative_to(root).as_posix() != _MANIFEST)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _publish(partial: Path, final: Path) -> None:
    """Rename a complete checkpoint folder to its final name (one ``rename``: atomic)."""
    if final.exists():  # the same step saved again: the old one goes first
        old = final.with_name(f".{final.name}.replaced-{uuid.uuid4().hex}")
        os.replace(final, old)
        shutil.rmtree(old, ignore_errors=True)
    os.replace(partial, final)
    _fsync_dir(final.parent)


def save_checkpoint(checkpoint: Checkpoint, directory: str | Path, step: int, *, keep_last: int = 2) -> Path:
    """Save ``checkpoint`` as ``<directory>/checkpoint-<step>``, complete or not at all.

    The components are written by :meth:`torchrl.checkpoint.Checkpoint.save` into a hidden
    ``.checkpoint-<step>.partial-<id>`` folder; then the size and SHA-256 of every file go into
    the manifest (``metadata.integrity``), every file is flushed to disk, and the folder is
    renamed to ``checkpoint-<step>``. Only then are checkpoints beyond the last ``keep_last``
    removed, with whatever an earlier, killed save left behind in ``directory``.

    Args:
        checkpoint (Checkpoint): the components to save.
        directory (str or Path): the rotation folder (``<run>/checkpoints``).
        step (int): the step (iteration) the checkpoint is named after.

    Keyword Args:
        keep_last (int): checkpoints kept in ``directory``. Defaults to 2.

    Returns:
        The checkpoint's path.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = save_checkpoint(Checkpoint(net=torch.nn.Linear(2, 1)), tmp, 3)
        ...     verify_checkpoint(path)
        ...     print(path.name, sorted(p.name for p in Path(tmp).iterdir()))
        checkpoint-000000000003 ['checkpoint-000000000003']
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for leftover in directory.iterdir():  # a killed save's partial or stage folder, or a tombstone
        if leftover.name.startswith(".") and leftover.name.lstrip(".").startswith(f"{CHECKPOINT_PREFIX}-"):
            shutil.rmtree(leftover, ignore_errors=True) if leftover.is_dir() else leftover.unlink(missing_ok=True)
    final = directory / f"{CHECKPOINT_PREFIX}-{step:012d}"
    partial = directory / f".{final.name}.partial-{uuid.uuid4().hex}"
    try:
        checkpoint.save(partial, metadata={"step": step})
        manifest = json.loads((partial / _MANIFEST).read_text())
        manifest["metadata"]["integrity"] = {
            "algorithm": "sha256",
            "files": {name: _digest(partial / name) for name in _checkpoint_files(partial)},
        }
        staged = partial / f".{_MANIFEST}.tmp"
        with open(staged, "w", encoding="utf-8") as file:
            json.dump(manifest, file, indent=2, sort_keys=True)
            file.write("\n")
            file.flush()
            os.fsync(file.fileno())
        os.replace(staged, partial / _MANIFEST)
        _fsync_dir(partial)
        _publish(partial, final)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    CheckpointRotation(directory, keep_last=keep_last, prefix=CHECKPOINT_PREFIX).prune()
    return final


def verify_checkpoint(path: str | Path) -> None:
    """Check every file of a checkpoint against the sizes and SHA-256 in its manifest.

    Args:
        path (str or Path): a checkpoint folder.

    Raises:
        ValueError: one line naming the checkpoint and the first file that is missing, has
            another size, or another checksum (or an unreadable manifest).

    A checkpoint written before integrity records existed (no ``metadata.integrity``) cannot be
    verified: it is loaded with a warning saying so.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = save_checkpoint(Checkpoint(net=torch.nn.Linear(2, 1)), tmp, 1)
        ...     weight = sorted((path / "components").rglob("*.memmap"))[0]
        ...     _ = weight.write_bytes(weight.read_bytes()[:3])
        ...     verify_checkpoint(path)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: checkpoint .../checkpoint-000000000001 is damaged: .../tensor_00000000.memmap has 3 bytes, its manifest says 8
    """
    path = Path(path)
    try:
        manifest = Checkpoint.manifest(path)
    except (CheckpointError, OSError, ValueError, TypeError) as err:
        raise ValueError(f"checkpoint {path}: its {_MANIFEST} cannot be read ({err})") from None
    integrity = (manifest.get("metadata") or {}).get("integrity")
    if integrity is None:
        warnings.warn(f"checkpoint {path} has no integrity record (saved before checksums were kept): "
                      "its files cannot be verified", stacklevel=2)
        return
    damaged = f"checkpoint {path} is damaged:"
    recorded = integrity.get("files", {})
    for name in sorted(set(_checkpoint_files(path)) - set(recorded)):
        raise ValueError(f"{damaged} {name} is not in its manifest's integrity record")
    for name, want in sorted(recorded.items()):
        file = path / name
        if not file.is_file():
            raise ValueError(f"{damaged} {name} is missing")
        size = file.stat().st_size
        if size != want["size"]:
            raise ValueError(f"{damaged} {name} has {size} bytes, its manifest says {want['size']}")
        got = _digest(file)["sha256"]
        if got != want["sha256"]:
            raise ValueError(f"{damaged} {name} does not match the SHA-256 in its manifest "
                             f"({got[:12]}... instead of {want['sha256'][:12]}...)")


def resolve_verified_checkpoint(resume: str | Path) -> Path:
    """The checkpoint ``resume`` names (a checkpoint, or a rotation folder: its latest), verified.

    A damaged latest checkpoint is refused, not skipped: the error names the previous one.

    Args:
        resume (str or Path): a checkpoint folder, or a folder of them (``<run>/checkpoints``).

    Returns:
        Path: the checkpoint, after :func:`verify_checkpoint` passed.

    Raises:
        ValueError: the checkpoint fails :func:`verify_checkpoint`.
        FileNotFoundError: no checkpoint at ``resume``.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     for step in (10, 20):
        ...         _ = save_checkpoint(Checkpoint(net=torch.nn.Linear(2, 1)), Path(tmp) / "checkpoints", step)
        ...     resolve_verified_checkpoint(Path(tmp) / "checkpoints").name  # the latest
        'checkpoint-000000000020'
    """
    path = resolve_checkpoint_path(resume)
    try:
        verify_checkpoint(path)
    except ValueError as err:
        ordered = list(CheckpointRotation(path.parent, keep_last=1, prefix=CHECKPOINT_PREFIX).checkpoints())
        earlier = ordered[:ordered.index(path)] if path in ordered else []
        hint = f"; the previous checkpoint is {earlier[-1]}" if earlier else ""
        raise ValueError(f"{err}{hint}") from None
    return path


class TrainingCheckpoint:
    """The components of a training run, saved every ``checkpoint_every`` iterations.

    Args:
        agent: the run's :class:`~torchrl_attention.training.agent.Agent`.
        cfg (DictConfig): the run's config (saved unresolved, for ``resume=``).
        run_dir (Path): the Hydra run directory; checkpoints go to
            ``<run_dir>/checkpoints/checkpoint-<iteration>`` (the last two are
            kept), a resumed run's too (the run it resumed from is not touched).
    """

    def __init__(self, agent: Any, cfg: DictConfig, run_dir: str | Path) -> None:
        self.run_state = {"iteration": 0, "frames": 0}
        self.metrics: dict[str, Any] = {"rows": []}
        components: dict[str, Any] = {
            "actor": agent.actor,
            "critic": agent.critic,
            "optimizer": agent.optimizer,
            "obs_norm": agent.obs_norm,
            "eval_obs_norm": agent.eval_obs_norm,
            "environments": EnvironmentState(agent.env, agent.collector),
            "rng": GlobalRNGState(),
            "run_state": self.run_state,
            "metrics": self.metrics,
            "config": OmegaConf.to_container(cfg, resolve=False),
        }
        if agent.memory is not None:
            components["memory"] = agent.memory
        if agent.reward_scaler is not None:
            components["reward_scaler"] = agent.reward_scaler
        if getattr(agent, "shadow", None) is not None:
            components["shadow_critic"] = agent.shadow
        if getattr(agent, "recent", None) is not None:
            components["recent_batches"] = agent.recent
        self.checkpoint = Checkpoint(**components)
        self.every = int(cfg.checkpoint_every)
        self.frames_per_batch = int(cfg.frames_per_batch)
        self.resume = cfg.resume or None
        # saves go to this run's folder (also when resuming: the source run is left as it was)
        self.directory = Path(run_dir) / "checkpoints"

    def save(self, iteration: int, rows: list, *, force: bool = False) -> Path | None:
        """Save after ``iteration`` when it is a multiple of ``checkpoint_every`` (or ``force``).

        Args:
            iteration (int): the iteration just finished (1-based).
            rows (list): the ``metrics.csv`` rows so far (stored with the checkpoint).

        Keyword Args:
            force (bool): save regardless of the schedule (the last iteration).

        Returns:
            The checkpoint path, or ``None`` when nothing was saved.
        """
        due = self.every > 0 and iteration % self.every == 0
        if not (due or force):
            return None
        self.run_state.update(iteration=iteration, frames=iteration * self.frames_per_batch)
        self.metrics["rows"] = [dict(r) for r in rows]
        path = save_checkpoint(self.checkpoint, self.directory, iteration, keep_last=2)
        log.info("saved checkpoint %s", path)
        return path

    def restore(self) -> tuple[int, list[dict[str, str]]]:
        """Load every component from ``cfg.resume``; return (iteration, metrics rows).

        Every file is first checked against the manifest's sizes and checksums
        (:func:`verify_checkpoint`; a ``ValueError`` names a damaged file). Then
        all components but ``config`` and ``rng`` are loaded, then ``rng`` last
        (``RunCheckpointer.restore``), strictly: a checkpoint of another variant
        (no memory, say) is refused.
        """
        if not self.resume:
            raise ValueError("restore needs cfg.resume, the checkpoint to continue from")
        path = resolve_verified_checkpoint(self.resume)
        RunCheckpointer(self.checkpoint, directory=None, interval=1, optional=(), resume_path=path).restore()
        log.info("restored checkpoint %s at iteration %s", path, self.run_state["iteration"])
        return int(self.run_state["iteration"]), [dict(r) for r in self.metrics["rows"]]
