"""Slow, obviously-correct float64 references for ``torchrl_attention.functional``.

Plain Python loops over ``math`` floats and a dense ``numpy.linalg.solve``: no
clamping, no chunking, no log-space tricks beyond subtracting the row max, so each
line reads as the formula in docs/method.md.
"""

from __future__ import annotations

import math

import numpy as np


def squared_distance(a, b):
    return sum((x - y) ** 2 for x, y in zip(a, b))


def kernel(a, b, beta_ker=1.0):
    return math.exp(-beta_ker * squared_distance(a, b))


def softmax_row(logits):
    finite = [x for x in logits if x != -math.inf]
    m = max(finite)
    e = [0.0 if x == -math.inf else math.exp(x - m) for x in logits]
    s = sum(e)
    return [x / s for x in e]


def log_kernel(a, b, beta_ker=1.0):
    return -beta_ker * sum((x - y) ** 2 for x, y in zip(a, b))


def attention_logits(q, keys, beta, beta_ker=1.0, kind="rbf"):
    """``beta * k(q, key_j)`` (``kind="rbf"``) or ``beta * log k(q, key_j)`` (``"gaussian"``) for each key."""
    if kind == "rbf":
        return [beta * kernel(q, k, beta_ker) for k in keys]
    return [beta * log_kernel(q, k, beta_ker) for k in keys]


def attention_value(query, keys, values, beta, beta_ker=1.0, exclude=None, kernel="rbf"):
    """``beta``: a number, or a list with one per query row."""
    out = []
    for m, q in enumerate(query):
        b = beta[m] if isinstance(beta, (list, tuple)) else beta
        logits = attention_logits(q, keys, b, beta_ker, kind=kernel)
        if exclude is not None and exclude[m] >= 0:
            logits[exclude[m]] = -math.inf
        if all(x == -math.inf for x in logits):
            out.append(0.0)
            continue
        w = softmax_row(logits)
        out.append(sum(wj * vj for wj, vj in zip(w, values)))
    return out


def attention_value_beta_derivative(query, keys, values, beta, beta_ker=1.0, exclude=None, kernel="rbf",
                                    step=1e-6):
    """d V(q_m) / d beta for each query row, by a central difference of :func:`attention_value`."""
    up = attention_value(query, keys, values, beta * (1 + step), beta_ker, exclude, kernel)
    down = attention_value(query, keys, values, beta * (1 - step), beta_ker, exclude, kernel)
    return [(u - d) / (2 * beta * step) for u, d in zip(up, down)]


def effective_keys(weights):
    return sum(weights) ** 2 / sum(w * w for w in weights)


def calibrate_beta(query, keys, n_eff, beta_ker=1.0, kernel="rbf", exclude=None, low=1e-4, high=1e8,
                   steps=100):
    """Per query row, bisection in log beta until the weights' effective number of keys is ``n_eff``."""
    out = []
    for m, q in enumerate(query):
        lo, hi = math.log(low), math.log(high)
        for _ in range(steps):
            mid = (lo + hi) / 2
            logits = attention_logits(q, keys, math.exp(mid), beta_ker, kind=kernel)
            if exclude is not None and exclude[m] >= 0:
                logits[exclude[m]] = -math.inf
            if effective_keys(softmax_row(logits)) > n_eff:
                lo = mid
            else:
                hi = mid
        out.append(math.exp((lo + hi) / 2))
    return out


def calibrate_beta_shared(query, keys, n_eff, beta_ker=1.0, kernel="rbf", max_rows=512, steps=100):
    """One beta: the geometric mean of :func:`calibrate_beta` over the rows ``i * M // max_rows``
    (``i < max_rows``; every row when ``M <= max_rows``)."""
    m = len(query)
    rows = list(range(m)) if m <= max_rows else [i * m // max_rows for i in range(max_rows)]
    betas = calibrate_beta([query[r] for r in rows], keys, n_eff, beta_ker, kernel, steps=steps)
    return math.exp(sum(math.log(b) for b in betas) / len(betas))


def calibrate_beta_ret(embedding, next_embedding, done, terminated, n_eff, beta_ker=1.0, kernel="rbf",
                       max_rows=512, steps=100):
    """:func:`calibrate_beta_shared` over attention-GAE's soft transitions: the next states of the
    non-terminated transitions as queries, the keys of :func:`soft_transitions` (None: all terminated)."""
    n = len(embedding)
    keys = list(embedding) + [next_embedding[i] for i in range(n) if (done[i] or terminated[i]) and not terminated[i]]
    query = [next_embedding[i] for i in range(n) if not terminated[i]]
    if not query:
        return None
    return calibrate_beta_shared(query, keys, n_eff, beta_ker, kernel, max_rows, steps)


def soft_transitions(embedding, next_embedding, done, terminated, value, next_value, beta_ret, beta_ker=1.0,
                     kernel="rbf"):
    """W' as a list of rows over keys = transitions + dangling next states, and V(keys)."""
    n = len(embedding)
    dangling = [i for i in range(n) if (done[i] or terminated[i]) and not terminated[i]]
    keys = list(embedding) + [next_embedding[i] for i in dangling]
    key_values = list(value) + [next_value[i] for i in dangling]
    rows = []
    for i in range(n):
        if terminated[i]:
            rows.append([0.0] * len(keys))
        else:
            rows.append(softmax_row(attention_logits(next_embedding[i], keys, beta_ret, beta_ker, kind=kernel)))
    return rows, key_values


def attention_gae(embedding, next_embedding, reward, value, next_value, done, terminated,
                  gamma, lmbda, beta_ret, beta_ker=1.0, recursion="implicit", kernel="rbf"):
    """(advantage, value_target) by the formulas of docs/method.md, dense float64 solve."""
    n = len(embedding)
    rows, key_values = soft_transitions(embedding, next_embedding, done, terminated, value, next_value,
                                        beta_ret, beta_ker, kernel)
    delta = [reward[i] + gamma * sum(w * v for w, v in zip(rows[i], key_values)) - value[i] for i in range(n)]
    if recursion == "implicit":
        system = np.eye(n) - gamma * lmbda * np.array([row[:n] for row in rows])
        adv = list(np.linalg.solve(system, np.array(delta)))
    else:
        adv = [0.0] * n
        acc = 0.0
        for t in reversed(range(n)):
            acc = delta[t] + (0.0 if (done[t] or terminated[t]) else gamma * lmbda * acc)
            adv[t] = acc
    return adv, [a + v for a, v in zip(adv, value)]


def attention_td_error(embedding, next_embedding, reward, value, next_value, done, terminated,
                       gamma, beta_ret, beta_ker=1.0):
    rows, key_values = soft_transitions(embedding, next_embedding, done, terminated, value, next_value,
                                        beta_ret, beta_ker)
    return [reward[i] + gamma * sum(w * v for w, v in zip(rows[i], key_values)) - value[i]
            for i in range(len(embedding))]


def attention_returns(embedding, next_embedding, reward, next_value, done, terminated, gamma, beta_ret,
                      beta_ker=1.0):
    """Q_hat = r + gamma * W' [Q_hat (transitions); V (dangling keys)], by dense solve."""
    n = len(embedding)
    rows, key_values = soft_transitions(embedding, next_embedding, done, terminated, [0.0] * n, next_value,
                                        beta_ret, beta_ker)
    w = np.array(rows)
    w_tt, w_td = w[:, :n], w[:, n:]
    boot = w_td @ np.array(key_values[n:]) if w_td.shape[1] else np.zeros(n)
    return list(np.linalg.solve(np.eye(n) - gamma * w_tt, np.array(reward) + gamma * boot))


def gae(reward, value, next_value, done, terminated, gamma, lmbda):
    """Plain GAE along the flat order (done cuts, terminated drops the bootstrap)."""
    n = len(reward)
    adv = [0.0] * n
    acc = 0.0
    for t in reversed(range(n)):
        boot = 0.0 if terminated[t] else next_value[t]
        delta = reward[t] + gamma * boot - value[t]
        acc = delta + (0.0 if (done[t] or terminated[t]) else gamma * lmbda * acc)
        adv[t] = acc
    return adv


def segment_returns(reward, done, gamma):
    out, g = [0.0] * len(reward), 0.0
    for i in reversed(range(len(reward))):
        g = reward[i] + (0.0 if done[i] else gamma * g)
        out[i] = g
    return out


def episode_ends_terminated(done_rows, terminated_rows):
    """Per step of each row (time runs along a row): the ``terminated`` flag of the first ``done`` at or
    after it in its row, ``False`` if none follows."""
    out = []
    for done, terminated in zip(done_rows, terminated_rows):
        row = []
        for t in range(len(done)):
            row.append(next((terminated[u] for u in range(t, len(done)) if done[u]), False))
        out.append(row)
    return out


def geppo_gain(log_prob, behaviour_log_prob, proximal_log_prob, advantage, clip_epsilon):
    """GePPO's clipped gain of each sample, as its paper writes it: min(r A, clip(r, r_k - eps, r_k + eps) A)."""
    out = []
    for lp, lpb, lpk, a in zip(log_prob, behaviour_log_prob, proximal_log_prob, advantage):
        r, rk = math.exp(lp - lpb), math.exp(lpk - lpb)
        clipped = min(max(r, rk - clip_epsilon), rk + clip_epsilon)
        out.append(min(r * a, clipped * a))
    return out


def total_variation(log_prob, proximal_log_prob, behaviour_log_prob):
    """0.5 * mean over samples of |pi / pi_b - pi_k / pi_b|."""
    terms = [abs(math.exp(lp - lpb) - math.exp(lpk - lpb))
             for lp, lpk, lpb in zip(log_prob, proximal_log_prob, behaviour_log_prob)]
    return 0.5 * sum(terms) / len(terms)


def residual_attention_value(query, keys, values, base_query, base_keys, beta, beta_ker=1.0, exclude=None,
                             kernel="rbf"):
    """b(q) + sum_j w_j (v_j - b(key_j)), the weights those of :func:`attention_value`."""
    residuals = [v - b for v, b in zip(values, base_keys)]
    correction = attention_value(query, keys, residuals, beta, beta_ker, exclude, kernel)
    return [b + c for b, c in zip(base_query, correction)]


def bisimulation_loss(embedding, next_embedding, reward, terminated, pair, gamma, reward_scale=1.0):
    """mean_i (||z_i - z_j|| - (c |r_i - r_j| + gamma (1 - t_i)(1 - t_j) ||z'_i - z'_j||))^2, j = pair[i]."""
    total = 0.0
    for i, j in enumerate(pair):
        distance = math.sqrt(squared_distance(embedding[i], embedding[j]))
        successors = 0.0 if terminated[i] or terminated[j] else math.sqrt(
            squared_distance(next_embedding[i], next_embedding[j]))
        target = reward_scale * abs(reward[i] - reward[j]) + gamma * successors
        total += (distance - target) ** 2
    return total / len(pair)
