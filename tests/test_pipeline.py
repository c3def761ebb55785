"""A real client: TorchRL's PPO MuJoCo loop (sota-implementations/ppo/ppo_mujoco.py) with its GAE and MLP
critic swapped for AttentionGAE, AttentionValueOperator and AttentionMemory, on a ParallelEnv of two
workers. Its pieces are upstream's: the transforms (VecNorm, ClipTransform, RewardSum, StepCounter,
DoubleToFloat), the collector's [num_envs, T] batches, ``data.reshape(-1)`` into a ReplayBuffer with
SamplerWithoutReplacement, advantages recomputed every epoch, ClipPPOLoss with two optimisers. The
only lines added are the memory's: built beside the critic, extended after each update."""
import pytest
import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.envs import (ClipTransform, DoubleToFloat, GymEnv, ParallelEnv, RewardSum, StepCounter,
                          TransformedEnv, VecNorm)
from torchrl.modules import ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator, make_encoder


def make_env():
    """Upstream's make_env, on InvertedPendulum-v5."""
    env = TransformedEnv(GymEnv("InvertedPendulum-v5"))
    env.append_transform(VecNorm(in_keys=["observation"], decay=0.99999, eps=1e-2))
    env.append_transform(ClipTransform(in_keys=["observation"], low=-10, high=10))
    env.append_transform(RewardSum())
    env.append_transform(StepCounter())
    env.append_transform(DoubleToFloat(in_keys=["observation"]))
    return env


@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning", "ignore::FutureWarning")
def test_torchrl_ppo_mujoco_loop_runs_with_the_attention_parts_on_a_parallel_env():
    torch.manual_seed(0)
    env = ParallelEnv(2, make_env)
    try:  # the workers are closed whatever fails
        _ppo_mujoco_loop(env)
    finally:
        if not env.is_closed:
            env.close()


def _ppo_mujoco_loop(env):
    env.set_seed(0)
    actor = ProbabilisticActor(
        TensorDictModule(nn.Sequential(nn.Linear(4, 64), nn.Tanh(), nn.Linear(64, 2), NormalParamExtractor()),
                         in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], spec=env.action_spec, distribution_class=TanhNormal,
        distribution_kwargs={"low": -3.0, "high": 3.0}, return_log_prob=True)
    memory = AttentionMemory(capacity=1500)                                   # added: the memory
    critic = AttentionValueOperator(make_encoder(4), memory, beta=10.0)       # swapped: the critic
    frames_per_batch, mini_batch_size, ppo_epochs = 500, 64, 2
    collector = Collector(env, actor, frames_per_batch=frames_per_batch, total_frames=2000,
                          max_frames_per_traj=-1)
    data_buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(frames_per_batch),
                                         sampler=SamplerWithoutReplacement(), batch_size=mini_batch_size)
    adv_module = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=False,  # swapped
                              vectorized=False)
    loss_module = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=0.2,
                              loss_critic_type="l2", entropy_coeff=0.0, critic_coeff=0.25, normalize_advantage=True)
    actor_optim = torch.optim.Adam(actor.parameters(), lr=3e-4, eps=1e-5)
    critic_optim = torch.optim.Adam(critic.parameters(), lr=3e-4, eps=1e-5)
    encoder_start = [p.detach().clone() for p in critic.parameters()]
    hard = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic, beta_ret=1e7)  # the check's, not the loop's
    sizes = []
    try:
        for data in collector:
            assert data.batch_size == (2, frames_per_batch // 2)  # [num_envs, T], time last
            # in the hard limit, over memory + batch, the advantages are GAE's with the same critic
            with torch.no_grad():
                ours, stock = hard(data.clone()), GAE(gamma=0.99, lmbda=0.95, value_network=critic)(data.clone())
            torch.testing.assert_close(ours["advantage"], stock["advantage"], rtol=1e-4, atol=1e-4)
            for _ in range(ppo_epochs):
                with torch.no_grad():
                    data = adv_module(data)
                data_buffer.extend(data.reshape(-1))
                for batch in data_buffer:
                    loss = loss_module(batch)
                    (loss["loss_objective"] + loss["loss_entropy"]).backward()
                    loss["loss_critic"].backward()
                    actor_optim.step()
                    critic_optim.step()
                    actor_optim.zero_grad()
                    critic_optim.zero_grad()
                    assert all(torch.isfinite(loss[k]) for k in ("loss_objective", "loss_critic"))
            memory.extend(data)                                               # added: after the update
            sizes.append(len(memory))
            collector.update_policy_weights_()
    finally:
        collector.shutdown()
    assert sizes == [500, 1000, 1500, 1500]  # grows after each update, then the FIFO keeps 1,500
    assert any(not torch.equal(a, b) for a, b in zip(encoder_start, critic.parameters()))  # the encoder learned
