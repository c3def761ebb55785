"""Snapshots of a trained att_ppo run's estimator state: its memory, its encoder and the next batch.

A snapshot (``.npz``) holds what the estimator sees at one point of a run: the memory as the run's
last checkpoint stored it, the encoder's weights, and the next batch the restored agent collects
(rewards scaled, segment ends marked, as in training), with the hyperparameters to rebuild the
critic and :class:`~torchrl_attention.AttentionGAE`.  The benchmarks time the critic and the
estimator on them (``scripts/bench_critic.py``, ``scripts/bench_estimator.py --late``); the
committed ones are ``docs/benchmarks/*.npz``.
"""

from __future__ import annotations

import json
import os

import torch


def make_snapshot(run_dir: str | os.PathLike, out: str | os.PathLike) -> None:
    """Write the snapshot of ``run_dir``'s last checkpoint to ``out``.

    Args:
        run_dir: an att_ppo run folder (its ``.hydra/config.yaml`` and ``checkpoints/``).
        out: the ``.npz`` file to write.

    Raises:
        ValueError: ``run_dir`` is not an att_ppo run (no memory to snapshot).
    """
    import tempfile

    import numpy as np
    from omegaconf import OmegaConf
    from torchrl.checkpoint import resolve_checkpoint_path

    from torchrl_attention.training.agent import make_agent
    from torchrl_attention.training.checkpointing import TrainingCheckpoint
    from torchrl_attention.training.loop import prepare_batch

    cfg = OmegaConf.load(os.path.join(run_dir, ".hydra", "config.yaml"))
    if cfg.variant.name != "att_ppo":
        raise ValueError(f"{run_dir} is a {cfg.variant.name} run, not att_ppo")
    cfg.resume = str(resolve_checkpoint_path(os.path.join(run_dir, "checkpoints")))
    agent = make_agent(cfg)
    with tempfile.TemporaryDirectory() as scratch:
        TrainingCheckpoint(agent, cfg, scratch).restore()
    batch = next(iter(agent.collector))
    prepare_batch(agent, batch)  # what the estimator sees in training: rewards scaled, segments ended
    arrays = {}
    for prefix, td in (("memory", agent.memory.read()), ("batch", batch)):
        for key in ("observation", ("next", "observation"), ("next", "reward"), ("next", "done"),
                    ("next", "terminated"), "value_target"):
            if key in td.keys(include_nested=True):
                name = "/".join((prefix,) + (key if isinstance(key, tuple) else (key,)))
                arrays[name] = td.get(key).numpy()
    for name, tensor in agent.encoder.state_dict().items():
        arrays[f"encoder/{name}"] = tensor.numpy()
    meta = {"config": OmegaConf.to_container(cfg.variant.encoder), "obs_dim": int(batch["observation"].shape[-1]),
            "beta_critic": float(agent.critic.beta), "beta_ret": float(agent.estimator.beta_ret),
            "beta_ker": float(agent.critic.beta_ker), "gamma": float(cfg.gamma), "lmbda": float(cfg.lmbda),
            "capacity": int(cfg.memory_capacity), "checkpoint": os.path.relpath(cfg.resume)}
    np.savez_compressed(out, meta=np.array(json.dumps(meta)), **arrays)
    agent.close()


def load_snapshot(path: str | os.PathLike, dtype: torch.dtype = torch.float32):
    """The estimator and the batch of a snapshot written by :func:`make_snapshot`.

    Args:
        path: the ``.npz`` file.
        dtype: of the floating-point data and the encoder (float64: a reference to compare with).

    Returns:
        ``(estimator, batch)``: an :class:`~torchrl_attention.AttentionGAE` whose critic attends over
        the snapshot's memory, and the batch (``[num_envs, T]``) it estimates next.

    Examples:
        A committed snapshot of a checkout (InvertedPendulum, after 50 iterations):

        >>> from pathlib import Path
        >>> import torchrl_attention
        >>> root = Path(torchrl_attention.__file__).resolve().parents[1]
        >>> estimator, batch = load_snapshot(root / "docs/benchmarks/late_ip_att_ppo_rn_seed0.npz")
        >>> len(estimator.memory), tuple(batch.batch_size)
        (6000, (8, 250))
    """
    import numpy as np
    from tensordict import TensorDict

    from torchrl_attention.critic import AttentionValueOperator
    from torchrl_attention.encoder import make_encoder
    from torchrl_attention.estimator import AttentionGAE
    from torchrl_attention.memory import AttentionMemory

    data = np.load(path)
    meta = json.loads(str(data["meta"]))
    enc = meta["config"]
    encoder = make_encoder(meta["obs_dim"], embed_dim=enc["embed_dim"], num_cells=enc["num_cells"])
    encoder.load_state_dict({k[len("encoder/"):]: torch.from_numpy(data[k]) for k in data.files
                             if k.startswith("encoder/")})
    encoder.to(dtype)

    def tensor(name):
        x = torch.from_numpy(data[name])
        return x.to(dtype) if x.is_floating_point() else x

    def tensordict(prefix, batch_dims):
        tree = {}
        for k in data.files:
            if k.startswith(prefix + "/"):
                *parents, leaf = k[len(prefix) + 1:].split("/")
                node = tree
                for p in parents:
                    node = node.setdefault(p, {})
                node[leaf] = tensor(k)
        shape = tree["observation"].shape[:batch_dims]
        return TensorDict(tree, batch_size=shape)

    memory = AttentionMemory(meta["capacity"])
    memory.extend(tensordict("memory", 1))
    critic = AttentionValueOperator(encoder, memory, beta=meta["beta_critic"], beta_ker=meta["beta_ker"])
    estimator = AttentionGAE(gamma=meta["gamma"], lmbda=meta["lmbda"], value_network=critic,
                             beta_ret=meta["beta_ret"], beta_ker=meta["beta_ker"])
    return estimator, tensordict("batch", 2)
