"""ReuseClipPPOLoss: TorchRL's ClipPPOLoss over the current batch and reused recent batches (GePPO's clip).

Keys and wiring only; the band and the distance are :mod:`torchrl_attention.functional.reuse`.
"""
from __future__ import annotations

from dataclasses import dataclass

from tensordict import NestedKey, TensorDictBase
from torchrl.objectives import ClipPPOLoss

from torchrl_attention.functional.reuse import reuse_clip_bounds

__all__ = ["ReuseClipPPOLoss"]


class ReuseClipPPOLoss(ClipPPOLoss):
    """:class:`~torchrl.objectives.ClipPPOLoss` for samples of several policies: the current batch and reused ones.

    Each sample carries, besides ClipPPOLoss's keys, the log-probability of its action under the
    policy the update starts from (``"proximal_log_prob"``: the behaviour log-probability itself for
    the current batch) and whether it was reused (``"reused"``, ``[..., 1]`` bool). Its ratio is taken
    against its behaviour policy (``sample_log_prob``) and clipped around the starting policy's own
    ratio, ``clip(r, r_k - clip_epsilon, r_k + clip_epsilon)``
    (:func:`~torchrl_attention.functional.reuse.reuse_clip_bounds`); a sample with
    ``proximal_log_prob == sample_log_prob`` is clipped as ClipPPOLoss clips it. The critic's loss
    is taken on the samples not reused only: a reused sample's value target is stale, and an
    attention critic's memory holds the reused samples themselves.

    Args and keyword args are ClipPPOLoss's (``delay_actor`` and ``max_importance_ratio`` are not
    taken: the starting policy's log-probabilities come with the data).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule, NormalParamExtractor
        >>> from torchrl.modules import ProbabilisticActor, TanhNormal
        >>> net = TensorDictModule(torch.nn.Sequential(torch.nn.Linear(3, 2), NormalParamExtractor()),
        ...                        in_keys=["observation"], out_keys=["loc", "scale"])
        >>> actor = ProbabilisticActor(net, in_keys=["loc", "scale"], distribution_class=TanhNormal,
        ...                            return_log_prob=True)
        >>> loss = ReuseClipPPOLoss(actor, clip_epsilon=0.1, entropy_bonus=False, functional=False)
        >>> data = actor(TensorDict({"observation": torch.randn(4, 3)}, [4])).detach()
        >>> data["proximal_log_prob"] = data["action_log_prob"] + torch.tensor([0.0, 0.0, 0.5, -0.5])
        >>> data["reused"] = torch.tensor([[False], [False], [True], [True]])
        >>> data["advantage"] = torch.ones(4, 1)
        >>> # r = 1 for all (the actor has not moved); the last sample's band around r_k = exp(-0.5) is
        >>> # [0.507, 0.707], so its clipped gain 0.707 is the smaller: -(1 + 1 + 1 + 0.707) / 4
        >>> round(loss(data)["loss_objective"].item(), 4)
        -0.9266
    """

    @dataclass
    class _AcceptedKeys(ClipPPOLoss._AcceptedKeys):
        """ClipPPOLoss's keys, and:

        Attributes:
            proximal_log_prob: the starting policy's log-probability of the action. Defaults to
                ``"proximal_log_prob"``.
            reused: whether a sample comes from a reused batch (``[..., 1]`` bool). Defaults to ``"reused"``.
        """

        proximal_log_prob: NestedKey = "proximal_log_prob"
        reused: NestedKey = "reused"

    default_keys = _AcceptedKeys

    def __init__(self, *args, **kwargs):
        for name in ("delay_actor", "max_importance_ratio"):
            if kwargs.get(name):
                raise ValueError(f"{name} is not taken: the starting policy's log-probabilities come with the "
                                 f"data (the 'proximal_log_prob' key)")
        super().__init__(*args, **kwargs)
        self._bounds = None

    @property
    def _clip_bounds(self):
        """The band of the forward under way (per sample), else ClipPPOLoss's."""
        return self._bounds if self._bounds is not None else super()._clip_bounds

    def _log_weight(self, tensordict: TensorDictBase, adv_shape):
        # ClipPPOLoss's log(pi / pi_b), then split at the starting policy: the clip acts on log(pi / pi_k),
        # the surrogate is weighted by pi / pi_b = (pi / pi_k) * r_k
        log_weight, dist, _, _ = super()._log_weight(tensordict, adv_shape)
        behaviour = tensordict.get(self.tensor_keys.sample_log_prob).reshape(adv_shape)
        proximal = tensordict.get(self.tensor_keys.proximal_log_prob)
        if proximal.requires_grad:
            raise RuntimeError(f"tensordict stored {self.tensor_keys.proximal_log_prob} requires grad.")
        log_rk = (proximal.reshape(adv_shape) - behaviour).unsqueeze(-1)
        self._bounds = reuse_clip_bounds(log_rk, clip_epsilon=float(self.clip_epsilon))
        log_weight = log_weight - log_rk
        return log_weight, dist, -log_weight.detach(), log_rk

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        try:
            return super().forward(tensordict)
        finally:
            self._bounds = None

    def loss_critic(self, tensordict: TensorDictBase):
        """ClipPPOLoss's critic loss over the samples not reused."""
        reused = tensordict.get(self.tensor_keys.reused).reshape(tensordict.batch_size).bool()
        if bool(reused.all()):
            raise ValueError("tensordict: every sample is reused, so the critic has nothing to regress on "
                             "(give each minibatch samples of the current batch)")
        return super().loss_critic(tensordict[~reused])
