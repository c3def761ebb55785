"""Benchmark the attention critic's minibatch step against its FLOP floor, on trained runs' memories.

    python scripts/bench_critic.py docs/benchmarks/*.npz     # one row per snapshot (stage of a run)
    python scripts/bench_critic.py --quick SNAPSHOT.npz      # fewer steps, for a smoke run
    python scripts/bench_critic.py --compile --no-floors --samples 1500 SNAPSHOT.npz   # eager against compiled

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

``--compile`` times the same step (the critic's forward through the TensorDict and the loss's
backward) eager, with its value checks (``validate=True``, the default) and without them, and with
the critic's ``compile=True`` (``torch.compile(critic_step, fullgraph=True)``), interleaved in one
process, over the whole memory and each ``--samples`` subset, ``--minibatch`` queries per step; the
first compiled call (compile and run) is timed on its own. Each row compiles anew
(``torch._dynamo.reset()``): graphs of the row's shapes, as a run whose shapes do not change gets.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402
from torch import nn  # noqa: E402

from torchrl_attention.critic import critic_step  # noqa: E402
from torchrl_attention.functional import attention_value, attention_weights  # noqa: E402
from torchrl_attention.training.malloc import keep_freed_memory  # noqa: E402
from torchrl_attention.training.snapshots import load_snapshot  # noqa: E402
from torchrl_attention.training.subnormals import SubnormalCounter  # noqa: E402

#: queries per critic step: the optimise phase's minibatch
MINIBATCH = 64


def median_ms(fn, steps):
    """Median milliseconds of ``fn()`` over ``steps`` calls, after 5 untimed ones."""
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
    """Matrix-product FLOPs of one critic step (see the module docstring).

    Args:
        layers: the encoder's ``nn.Linear`` layers, first to last.
        rows: the rows the encoder runs over (minibatch + memory).
        queries: the minibatch's queries; ``keys``: the memory's keys; ``d``: the embedding's width.

    Returns:
        The encoder's forward, its weight gradients and its input gradients but the first layer's, and
        the attention's distance, weighting and two gradient products, in FLOPs.

    Examples:
        >>> step_flops([nn.Linear(3, 5), nn.Linear(5, 2)], rows=7, queries=4, keys=6, d=2)
        1272
    """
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
    """The exact critic step on the snapshot at ``path`` against its floors (medians over ``steps``)."""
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


def _minibatch(critic, batch, seed=0, size=MINIBATCH):
    """A fixed minibatch of the snapshot's next batch and value targets of the memory's scale."""
    flat = batch.reshape(-1)
    g = torch.Generator().manual_seed(seed)
    idx = torch.randperm(flat.shape[0], generator=g)[:size]
    with torch.no_grad():
        stored_targets = critic.memory.read(keys=["value_target"])["value_target"].reshape(-1)
    target = stored_targets[torch.randint(stored_targets.shape[0], (size,), generator=g)].reshape(-1, 1)
    return flat[idx].select("observation").clone(), target, stored_targets


def _value_and_grad(critic, minibatch, target):
    """The critic's values on ``minibatch`` and the encoder's gradient of the step's loss (flat)."""
    critic.encoder.zero_grad(set_to_none=True)
    value = critic(minibatch.clone())["state_value"]
    (0.5 * (value - target).square().mean()).backward()
    grad = torch.cat([p.grad.reshape(-1) for p in critic.encoder.parameters()])
    return value.detach().reshape(-1), grad


def compare_sampled(path, sample, draws=32, seed=0):
    """``memory_sample=sample`` against the exact critic step on one snapshot's minibatch.

    Returns ``value_error`` (RMS of sampled minus exact values over the minibatch, relative to the
    memory's value-target spread, mean over ``draws`` draws of the subset), ``cosine`` (the mean
    over draws of one draw's encoder gradient's cosine with the exact gradient) and
    ``mean_cosine`` (the cosine of the gradient averaged over the draws: near 1 when the sampled
    gradient is nearly unbiased), and the effective keys per query of the exact softmax
    (``1 / sum w^2``, median over the minibatch).
    """
    estimator, batch = load_snapshot(path)
    critic = estimator.value_network
    minibatch, target, stored_targets = _minibatch(critic, batch, seed)
    exact_value, exact_grad = _value_and_grad(critic, minibatch, target)
    critic.memory_sample = sample
    torch.manual_seed(seed)
    errors, cosines, grads = [], [], []
    for _ in range(draws):
        value, grad = _value_and_grad(critic, minibatch, target)
        errors.append(float((value - exact_value).square().mean().sqrt() / stored_targets.std()))
        cosines.append(float(torch.nn.functional.cosine_similarity(grad, exact_grad, dim=0)))
        grads.append(grad)
    mean_grad = torch.stack(grads).mean(0)
    with torch.no_grad():
        obs = critic.memory.read(keys=["observation"])["observation"]
        w = attention_weights(critic.encoder(minibatch["observation"]), critic.encoder(obs), beta=critic.beta,
                              beta_ker=critic.beta_ker)
    return {"value_error": statistics.mean(errors), "cosine": statistics.mean(cosines),
            "mean_cosine": float(torch.nn.functional.cosine_similarity(mean_grad, exact_grad, dim=0)),
            "effective_keys": float((1.0 / w.square().sum(-1)).median()), "memory": obs.shape[0]}


def sampled_step_ms(path, samples, steps):
    """Median ms of the critic step, exact (``None``) and at each ``memory_sample``, interleaved."""
    estimator, batch = load_snapshot(path)
    critic = estimator.value_network
    minibatch, target, _ = _minibatch(critic, batch)
    times = {sample: [] for sample in samples}
    for _ in range(5):
        for sample in samples:
            critic.memory_sample = sample
            _value_and_grad(critic, minibatch, target)
    for _ in range(steps):
        for sample in samples:
            critic.memory_sample = sample
            start = time.perf_counter()
            _value_and_grad(critic, minibatch, target)
            times[sample].append(time.perf_counter() - start)
    return {sample: 1e3 * statistics.median(t) for sample, t in times.items()}


def compiled_step_ms(path, samples, steps, minibatch=MINIBATCH):
    """The critic step eager (value checks on; off) and compiled, interleaved, at each ``memory_sample``
    (``None``: the whole memory): ``{sample: {"eager": ms, "eager_unchecked": ms, "compiled": ms,
    "first_call_s": s, "keys": n}}``, medians over ``steps`` steps."""
    estimator, batch = load_snapshot(path)
    critic = estimator.value_network
    minibatch_td, target, stored_targets = _minibatch(critic, batch, size=minibatch)
    out = {}
    for sample in samples:
        critic.memory_sample = sample
        torch._dynamo.reset()  # this row's own graphs (a shape seen before would make them dynamic)
        compiled = torch.compile(critic_step, fullgraph=True)
        modes = {"eager": (critic_step, True), "eager_unchecked": (critic_step, False), "compiled": (compiled, True)}
        critic.step = compiled
        start = time.perf_counter()
        _value_and_grad(critic, minibatch_td, target)
        first_call = time.perf_counter() - start
        times = {mode: [] for mode in modes}
        for round_ in range(5 + steps):
            for mode, (step, validate) in modes.items():
                critic.step, critic.validate = step, validate
                start = time.perf_counter()
                _value_and_grad(critic, minibatch_td, target)
                if round_ >= 5:  # after 5 warm-up rounds
                    times[mode].append(time.perf_counter() - start)
        critic.step, critic.validate = critic_step, True
        keys = stored_targets.shape[0] if sample is None else min(sample, stored_targets.shape[0])
        out[sample] = {mode: 1e3 * statistics.median(t) for mode, t in times.items()}
        out[sample].update(first_call_s=first_call, keys=keys)
    return out


def subnormal_counts(path):
    """Subnormal floats produced by one critic step and by one estimator call on a snapshot,
    with the operations that produced most of them
    (:class:`~torchrl_attention.training.subnormals.SubnormalCounter`)."""
    estimator, batch = load_snapshot(path)
    critic = estimator.value_network
    minibatch, target, _ = _minibatch(critic, batch)
    out = {}
    with SubnormalCounter() as counter:
        _value_and_grad(critic, minibatch, target)
    out["step"] = counter
    with torch.no_grad(), SubnormalCounter() as counter:
        estimator(batch.clone())
    out["estimator"] = counter
    return out


def main(argv: list[str] | None = None) -> None:
    """The benchmark, from the command line (``argv``: its arguments; None: ``sys.argv[1:]``)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("snapshots", nargs="+", help="snapshots written by bench_estimator.py --snapshot")
    parser.add_argument("--steps", type=int, default=200, help="critic steps timed per snapshot")
    parser.add_argument("--quick", action="store_true", help="20 steps (smoke run)")
    parser.add_argument("--samples", type=int, nargs="*", default=[3000, 1500, 750],
                        help="memory_sample values compared with the exact step (none: skip that table)")
    parser.add_argument("--draws", type=int, default=32, help="subset draws per memory_sample for the errors")
    parser.add_argument("--floors", action=argparse.BooleanOptionalAction, default=True,
                        help="the exact step against its floors (first table)")
    parser.add_argument("--subnormals", action="store_true", help="count subnormal floats per operation")
    parser.add_argument("--compile", action="store_true",
                        help="the step eager against compiled (torch.compile), over the memory and each --samples")
    parser.add_argument("--minibatch", type=int, default=MINIBATCH, help="queries per step of the --compile table")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    keep_freed_memory()  # as the training app does
    steps = 20 if args.quick else args.steps
    draws = 4 if args.quick else args.draws
    if args.floors:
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
    if args.samples:
        print(f"\nmemory_sample against the exact step (interleaved, median of {steps} steps; errors over "
              f"{draws} subset draws)")
        print("| snapshot | effective keys | memory_sample | step ms | exact / sampled | value error "
              "| gradient cosine | cosine of mean gradient |\n|---|---:|---:|---:|---:|---:|---:|---:|")
        for path in args.snapshots:
            times = sampled_step_ms(path, [None, *args.samples], steps)
            name = os.path.basename(path)
            print(f"| {name} | | exact | {times[None]:.2f} | 1.00x | 0 | 1 | 1 |", flush=True)
            for sample in args.samples:
                r = compare_sampled(path, sample, draws)
                print(f"| {name} | {r['effective_keys']:.0f} | {sample} | {times[sample]:.2f} | "
                      f"{times[None] / times[sample]:.2f}x | {r['value_error']:.4f} | {r['cosine']:.3f} | "
                      f"{r['mean_cosine']:.4f} |", flush=True)
        print("(value error: RMS of sampled - exact values over the minibatch / std of the memory's value "
              "targets; cosines: of the encoder's gradient with the exact one)")
    if args.compile:
        print(f"\ncritic step (forward and backward), eager against torch.compile(critic_step, fullgraph=True), "
              f"minibatch {args.minibatch}, one thread (interleaved, median of {steps} steps)")
        print("| snapshot | keys | eager ms | eager validate=False ms | compiled ms | eager / compiled "
              "| first compiled call s |\n|---|---:|---:|---:|---:|---:|---:|")
        for path in args.snapshots:
            for r in compiled_step_ms(path, [None, *args.samples], steps, args.minibatch).values():
                print(f"| {os.path.basename(path)} | {r['keys']} | {r['eager']:.2f} | {r['eager_unchecked']:.2f} | "
                      f"{r['compiled']:.2f} | {r['eager'] / r['compiled']:.2f}x | {r['first_call_s']:.1f} |",
                      flush=True)
        print("(first compiled call: compiling the step's forward and backward graphs, and running them once)")
    if args.subnormals:
        print("\nsubnormal floats produced (one critic step; one estimator call), by operation")
        for path in args.snapshots:
            for part, counter in subnormal_counts(path).items():
                top = ", ".join(f"{op} {n}" for op, n in counter.counts.most_common(4)) or "none"
                print(f"{os.path.basename(path)} {part}: {counter.total} ({top})", flush=True)


if __name__ == "__main__":
    main()
