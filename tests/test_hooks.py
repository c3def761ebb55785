"""torchrl_attention.hooks: TorchRL's PPOTrainer trains att_ppo with gae=AttentionGAE and the memory's hook."""

import pytest
import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.envs import DoubleToFloat, GymEnv, TransformedEnv
from torchrl.modules import ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss

from pipeline import watch_trainer
from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator, make_encoder
from torchrl_attention.hooks import AttentionMemoryHook

FRAMES_PER_BATCH, ITERATIONS = 200, 3
# TorchRL 0.15's trainers warn about themselves: a prototype, and their own "optimizer" hook stage
PROTOTYPE = "ignore:.*is an experimental/prototype feature:UserWarning"
OWN_STAGE = "ignore:The '(optimizer|post_loss)' hook stage will be replaced:FutureWarning"


def _trainer(memory, *, gae=None):
    from torchrl.trainers.algorithms import PPOTrainer

    torch.manual_seed(0)
    env = TransformedEnv(GymEnv("InvertedPendulum-v5"), DoubleToFloat())
    env.set_seed(0)
    actor = ProbabilisticActor(
        TensorDictModule(nn.Sequential(nn.Linear(4, 32), nn.Tanh(), nn.Linear(32, 2), NormalParamExtractor()),
                         in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=TanhNormal, spec=env.action_spec,
        distribution_kwargs={"low": -3.0, "high": 3.0}, return_log_prob=True)
    critic = AttentionValueOperator(make_encoder(4), memory, beta=10.0)
    loss = ClipPPOLoss(actor, critic, loss_critic_type="l2")
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, beta_ret=100.0) if gae is None else gae
    collector = Collector(env, actor, frames_per_batch=FRAMES_PER_BATCH, total_frames=FRAMES_PER_BATCH * ITERATIONS,
                          auto_register_policy_transforms=True)
    replay = TensorDictReplayBuffer(storage=LazyTensorStorage(FRAMES_PER_BATCH), sampler=SamplerWithoutReplacement(),
                                    batch_size=64)
    trainer = PPOTrainer(collector=collector, total_frames=FRAMES_PER_BATCH * ITERATIONS, frame_skip=1,
                         optim_steps_per_batch=None, loss_module=loss,
                         optimizer=torch.optim.Adam(loss.parameters(), lr=3e-4), gae=estimator,
                         replay_buffer=replay, num_epochs=2, progress_bar=False, enable_logging=False)
    return trainer, critic, estimator


@pytest.mark.filterwarnings(PROTOTYPE, OWN_STAGE)
def test_ppo_trainer_with_attention_gae_and_the_hook_trains_att_ppo():
    memory = AttentionMemory(capacity=FRAMES_PER_BATCH * ITERATIONS)
    trainer, critic, estimator = _trainer(memory)
    AttentionMemoryHook(memory).register(trainer)
    seen, sizes = watch_trainer(trainer, estimator, critic, memory)
    trainer.train()
    assert sizes == [FRAMES_PER_BATCH, 2 * FRAMES_PER_BATCH, 3 * FRAMES_PER_BATCH]  # grows after each update
    assert [n for n, _, _ in seen] == [0, 0, FRAMES_PER_BATCH, FRAMES_PER_BATCH, 2 * FRAMES_PER_BATCH,
                                       2 * FRAMES_PER_BATCH]  # two epochs a batch, the batch not yet in
    assert all(same for _, same, _ in seen)  # the advantages the loss read are AttentionGAE's
    assert not any(gae for n, _, gae in seen if n)  # and not GAE's, once there is a memory to attend over
    stored = memory.read()
    assert "value_target" in stored.keys() and torch.isfinite(stored["value_target"]).all()


@pytest.mark.filterwarnings(PROTOTYPE, OWN_STAGE)
def test_without_the_hook_the_memory_stays_empty():
    """The must-differ case: the trainer alone never stores (the critic stays on its empty-memory rule)."""
    memory = AttentionMemory(capacity=FRAMES_PER_BATCH * ITERATIONS)
    trainer, _, _ = _trainer(memory)
    trainer.train()
    assert len(memory) == 0


def test_the_hook_puts_the_memory_into_the_state_and_back():
    from tensordict import TensorDict

    memory = AttentionMemory(capacity=10)
    batch = TensorDict({"observation": torch.randn(4, 3), "value_target": torch.randn(4, 1),
                        "next": {"observation": torch.randn(4, 3), "reward": torch.randn(4, 1),
                                 "done": torch.zeros(4, 1, dtype=torch.bool),
                                 "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, batch_size=[4])
    hook = AttentionMemoryHook(memory)
    assert hook.remember(batch) is batch
    hook.store()
    hook.store()  # nothing kept since: nothing stored twice
    assert len(memory) == 4
    other = AttentionMemoryHook(AttentionMemory(capacity=10))
    other.load_state_dict(hook.state_dict())
    assert torch.equal(other.memory.read()["observation"], memory.read()["observation"])


def test_the_hook_refuses_what_is_not_a_memory():
    with pytest.raises(ValueError, match="memory must be an AttentionMemory, got list"):
        AttentionMemoryHook([])
