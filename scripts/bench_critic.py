"""Benchmark the attention critic's minibatch step against its FLOP floor, on trained runs' memories.

    python scripts/bench_critic.py docs/benchmarks/*.npz     # one row per snapshot (stage of a run)
    python scripts/bench_critic.py --quick SNAPSHOT.npz      # fewer steps, for a smoke run

One critic step is what ClipPPOLoss's critic half does on every minibatch of the optimise
phase: the encoder over the 64 minibatch observations and the whole memory in one call, the
attention of the 64 queries over the memory's keys, the squared error against value targets,
and its backward (through the queries and the keys, into the encoder's weights). It runs on a
snapshot written by ``bench_estimator.py --snapshot`` (a trained att_ppo run's memory and
encoder, at the iteration the run had reached), so each snapshot is one stage of a run.

Two floors. The compute floor is the step's two computations timed alone, back to back: the
encoder's forward and backward over the same rows (minibatch + memory) and the attention's forward
and backward over the same embeddings; what the step costs beyond it is plumbing (the loss, the
TensorDict, the memory read). The FLOP floor is the step's matrix-product FLOPs (encoder forward,
its weight gradients and its input gradients but the first layer's, the attention's distance,
weighting and two gradient products) at the rate of one 1024 x 1024 x 1024 float32 product in the
same process: elementwise work no product does (two exponentials per attention weight, a sigmoid
per hidden unit) is not in it. The GEMM floor is those same matrix products run back to back at
their own shapes (skinny products: 6,064 x 9 @ 9 x 64 runs far below the 1024^3 rate), nothing
else: no implementation of the step that computes them with PyTorch's CPU BLAS is faster.
Times are medians over ``--steps`` steps, one torch thread.
"""

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402
from torch import nn  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_estimator import load_snapshot  # noqa: E402

from torchrl_attention.functional import attention_value  # noqa: E402
from torchrl_attention.training.malloc import keep_freed_memory  # noqa: E402

torch.set_num_threads(1)
keep_freed_memory()  # as scripts/train.py does

MINIBATCH = 64


def median_ms(fn, steps):
    for _ in range(5):
        fn()
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def gemm_rate(size=1024):
    """FLOP/s of one ``size^3`` float32 matrix product (best of 10)."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    for _ in range(3):
        a @ b
    best = min(_timed(lambda: a @ b) for _ in range(10))
    return 2 * size**3 / best


def _timed(fn):
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def step_flops(layers, rows, queries, keys, d):
    """Matrix-product FLOPs of one critic step (see the module docstring)."""
    encoder = sum(2 * rows * layer.in_features * layer.out_features for layer in layers)
    input_grads = sum(2 * rows * layer.in_features * layer.out_features for layer in layers[1:])
    attention = 2 * queries * keys * (d + 2) + 2 * queries * keys + 2 * (2 * queries * keys * d)
    return 2 * encoder + input_grads + attention


def gemm_products(layers, rows, queries, keys, d, steps):
    """Median ms of the step's matrix products alone, at their shapes, in the layouts the step uses."""
    g = torch.Generator().manual_seed(0)
    hidden = [torch.randn(rows, layer.in_features, generator=g) for layer in layers]
    grads = [torch.randn(rows, layer.out_features, generator=g) for layer in layers]
    q_aug, k_aug = torch.randn(queries, d + 2, generator=g), torch.randn(keys, d + 2, generator=g)
    w, v = torch.rand(queries, keys, generator=g), torch.randn(keys, generator=g)
    q, k = torch.randn(queries, d, generator=g), torch.randn(keys, d, generator=g)

    def products():
        for layer, h, grad in zip(layers, hidden, grads):  # forward, weight and input gradients
            torch.addmm(layer.bias, h, layer.weight.T)
            if h.shape[1] < grad.shape[1]:
                (h.T @ grad).T  # noqa: B018  (the layout TanhMLP uses for a narrow input)
            else:
                grad.T @ h  # noqa: B018
        for layer, grad in zip(layers[1:], grads[1:]):
            grad @ layer.weight  # noqa: B018
        q_aug @ k_aug.T  # noqa: B018  (distances, then the weighted values and both gradient products)
        w @ v  # noqa: B018
        w @ k  # noqa: B018
        w.T @ q  # noqa: B018

    with torch.no_grad():
        return median_ms(products, steps)


def bench_snapshot(path, steps):
    estimator, batch = load_snapshot(path)
    critic = estimator.value_network
    encoder = critic.encoder
    flat = batch.reshape(-1)
    g = torch.Generator().manual_seed(0)
    idx = torch.randperm(flat.shape[0], generator=g)[:MINIBATCH]
    minibatch = flat[idx].select("observation").clone()
    with torch.no_grad():  # targets of the right scale: the memory's own
        stored_targets = critic.memory.read(keys=["value_target"])["value_target"]
    target = stored_targets[torch.randint(stored_targets.shape[0], (MINIBATCH,), generator=g)].reshape(-1, 1)

    def critic_step():
        value = critic(minibatch.clone())["state_value"]
        loss = 0.5 * (value - target).square().mean()
        encoder.zero_grad(set_to_none=True)
        loss.backward()

    stored_obs = critic.memory.read(keys=["observation"])["observation"]
    obs = torch.cat([minibatch["observation"], stored_obs])

    def encoder_step():
        encoder.zero_grad(set_to_none=True)
        encoder(obs).backward(torch.ones(obs.shape[0], encoder[-1].out_features))

    with torch.no_grad():
        embedding = encoder(obs)
    query = embedding[:MINIBATCH].clone().requires_grad_()
    keys = embedding[MINIBATCH:].clone().requires_grad_()
    values = stored_targets.reshape(-1)

    def attention_step():
        attention_value(query, keys, values, beta=critic.beta, beta_ker=critic.beta_ker).sum().backward()

    layers = [m for m in encoder.modules() if isinstance(m, nn.Linear)]
    flops = step_flops(layers, obs.shape[0], MINIBATCH, keys.shape[0], keys.shape[1])
    rate = gemm_rate()
    gemm_ms = gemm_products(layers, obs.shape[0], MINIBATCH, keys.shape[0], keys.shape[1], steps)
    return {
        "gemm_ms": gemm_ms,
        "step_ms": median_ms(critic_step, steps),
        "encoder_ms": median_ms(encoder_step, steps),
        "attention_ms": median_ms(attention_step, steps),
        "floor_ms": 1e3 * flops / rate,
        "gflops": rate / 1e9,
        "memory": stored_obs.shape[0],
        "d": keys.shape[1],
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshots", nargs="+", help="snapshots written by bench_estimator.py --snapshot")
    parser.add_argument("--steps", type=int, default=200, help="critic steps timed per snapshot")
    parser.add_argument("--quick", action="store_true", help="20 steps (smoke run)")
    args = parser.parse_args()
    steps = 20 if args.quick else args.steps
    print(f"attention critic step (minibatch {MINIBATCH}), one thread, median of {steps} steps")
    print("| snapshot | memory | d | step ms | compute floor ms | step / compute | encoder ms | attention ms "
          "| FLOP floor ms | step / FLOP floor | GEMM floor ms | GEMM floor / FLOP floor | GEMM GFLOP/s |"
          "\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for path in args.snapshots:
        r = bench_snapshot(path, steps)
        compute = r["encoder_ms"] + r["attention_ms"]
        print(f"| {os.path.basename(path)} | {r['memory']} | {r['d']} | {r['step_ms']:.2f} | {compute:.2f} | "
              f"{r['step_ms'] / compute:.2f}x | {r['encoder_ms']:.2f} | {r['attention_ms']:.2f} | "
              f"{r['floor_ms']:.2f} | {r['step_ms'] / r['floor_ms']:.2f}x | {r['gemm_ms']:.2f} | "
              f"{r['gemm_ms'] / r['floor_ms']:.2f}x | {r['gflops']:.0f} |", flush=True)

if __name__ == "__main__":
    main()
