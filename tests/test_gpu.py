"""On a CUDA device: the functional math and the TorchRL modules give what they give on the CPU.

Skipped without a GPU (``pytest -m gpu`` runs only these on a GPU machine)."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_attention import AttentionGAE, AttentionMemory, AttentionValueOperator, make_encoder
from torchrl_attention.functional import attention_gae, attention_value

pytestmark = [pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


def _walk(n, d, seed):
    g = torch.Generator().manual_seed(seed)
    steps = torch.randn(n + 1, d, generator=g) * 0.15
    walk = steps.cumsum(0)
    done = torch.zeros(n, dtype=torch.bool)
    done[n // 2] = done[-1] = True
    terminated = torch.zeros(n, dtype=torch.bool)
    terminated[n // 2] = True
    return (walk[:-1].contiguous(), walk[1:].contiguous(), torch.randn(n, generator=g), torch.randn(n, generator=g),
            torch.randn(n, generator=g), done, terminated)


@pytest.mark.parametrize("scale", [0.05, 1.0])  # clustered (dense W') and spread (sparse W')
def test_attention_gae_on_cuda_matches_cpu(scale):
    emb, next_emb, *rest = _walk(600, 8, seed=0)
    data = (emb * scale, next_emb * scale, *rest)
    kw = dict(gamma=0.99, lmbda=0.95, beta_ret=100.0)
    adv, target = attention_gae(*data, **kw)
    adv_gpu, target_gpu = attention_gae(*(x.cuda() for x in data), **kw)
    torch.testing.assert_close(adv_gpu.cpu(), adv, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(target_gpu.cpu(), target, rtol=1e-4, atol=1e-4)


def test_attention_value_and_its_gradient_on_cuda_match_cpu():
    g = torch.Generator().manual_seed(1)
    q, k, v = torch.randn(64, 8, generator=g) * 0.3, torch.randn(500, 8, generator=g) * 0.3, torch.randn(500, generator=g)
    grads = []
    for device in ("cpu", "cuda"):
        qd, kd = q.to(device).requires_grad_(), k.to(device).requires_grad_()
        out = attention_value(qd, kd, v.to(device), beta=10.0)
        out.sum().backward()
        grads.append((out.detach().cpu(), qd.grad.cpu(), kd.grad.cpu()))
    for cpu, gpu in zip(*grads):
        torch.testing.assert_close(gpu, cpu, rtol=1e-4, atol=1e-5)


def test_critic_and_estimator_run_on_cuda():
    n = 40
    memory = AttentionMemory(100, device="cuda")
    def batch():
        return TensorDict({
            "observation": torch.randn(n, 3), "value_target": torch.randn(n, 1),
            "next": {"observation": torch.randn(n, 3), "reward": torch.randn(n, 1),
                     "done": torch.zeros(n, 1, dtype=torch.bool), "terminated": torch.zeros(n, 1, dtype=torch.bool)},
        }, batch_size=[n]).to("cuda")
    memory.extend(batch())
    critic = AttentionValueOperator(make_encoder(3).cuda(), memory, beta=10.0)
    estimator = AttentionGAE(gamma=0.99, lmbda=0.95, value_network=critic)
    out = estimator(batch().unsqueeze(0))
    assert out["advantage"].device.type == "cuda" and torch.isfinite(out["advantage"]).all()
    value = critic(batch())["state_value"]
    value.sum().backward()
    assert all(p.grad is not None and p.grad.device.type == "cuda" for p in critic.encoder.parameters())


def test_memory_with_terminal_reserve_on_cuda_reads_what_it_reads_on_cpu():
    g = torch.Generator().manual_seed(2)
    memories = {device: AttentionMemory(30, terminal_capacity=20, device=device) for device in ("cpu", "cuda")}
    for size in ((2, 20), (2, 20), (50,), (3, 10)):  # evictions into the reserve, an oversized batch
        done = torch.rand(size, generator=g) < 0.2
        batch = TensorDict({
            "observation": torch.randn(*size, 3, generator=g), "value_target": torch.randn(*size, 1, generator=g),
            "next": {"observation": torch.randn(*size, 3, generator=g), "reward": torch.randn(*size, 1, generator=g),
                     "done": done.unsqueeze(-1), "terminated": (done & (torch.rand(size, generator=g) < 0.5)).unsqueeze(-1)},
        }, batch_size=size)
        for device, memory in memories.items():
            memory.extend(batch.to(device))
    cpu, cuda = memories["cpu"], memories["cuda"]
    assert cuda.terminal_len == cpu.terminal_len > 0
    assert (cuda.read().cpu() == cpu.read()).all()
    restored = AttentionMemory(30, terminal_capacity=20, device="cuda")
    restored.load_state_dict(cpu.state_dict())  # a CPU checkpoint onto the GPU
    assert restored.read().device.type == "cuda" and (restored.read().cpu() == cpu.read()).all()
