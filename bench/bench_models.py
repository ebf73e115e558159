"""Controller step cost on the Ant "high" net (28-256-128-8), relative to a plain forward.

Every figure is a median over repeated batches, all timed in this one run, so the
ratios compare like with like on a shared, noisy machine.
"""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

import wnchl
from bench.common import Row, median_time
from wnchl.models.base import role_coefficients, vecmat
from wnchl.nets import Net

SIZES = (28, 256, 128, 8)


def _plain_forward(weights: list[np.ndarray]):
    def f(obs: np.ndarray) -> np.ndarray:
        a = np.tanh(obs)
        for w in weights:
            a = np.tanh(a @ w)
        return a

    return f


def _naive_wnchl(ctrl):
    """WNcHL with the weights rebuilt from the window (dense 2ΔW = U Vᵀ per slot).

    The rule-dependent factors are computed once, outside the step, as any real
    implementation would; the step rebuilds every weight from the window.
    """
    net = ctrl.net
    coefs = [role_coefficients(ctrl.rules, net, l) for l in range(1, net.n_layers + 1)]
    return lambda: _naive_wnchl_step(ctrl, coefs)


def _naive_wnchl_step(ctrl, coefs) -> None:
    net = ctrl.net
    win = ctrl.window[0, : ctrl.filled]
    a = np.tanh(np.zeros(net.sizes[0]))
    for l in range(1, net.n_layers + 1):
        kp, k0, lq, l0 = coefs[l - 1]
        w = np.zeros((net.sizes[l - 1], net.sizes[l]))
        for k in range(win.shape[0]):
            u = win[k, net.layer_slice(l - 1)][:, None] * kp[0] + k0[0]
            v = win[k, net.layer_slice(l)][:, None] * lq[0] + l0[0]
            w += 0.5 * (u @ v.T)
        a = np.tanh(a @ w)


def macs(sizes: tuple[int, ...], mw: int) -> tuple[int, int, int]:
    """Multiply-adds per step: (low-rank structured, low-rank dense-8, naive rebuild).

    Structured = docs/models.md's sums (what the C does): per slot x∘p^k and 4 pre sums
    (5 n_in) and ~6 terms per post neuron, plus 4 slot-free sums per side.
    Dense-8 = the numpy form: x·U and s·V over all 8 columns per slot, plus filling
    one slot's U and V. Naive = rebuilding W (4 product terms per synapse per slot,
    constant factors precomputed) then the forward pass.
    """
    structured = dense = naive = 0
    for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
        structured += mw * (5 * n_in + 6 * n_out) + 4 * (n_in + n_out)
        dense += 8 * mw * (n_in + n_out) + 8 * (n_in + n_out)
        naive += mw * 4 * n_in * n_out + n_in * n_out
    return structured, dense, naive


def run() -> list[Row]:
    # One BLAS thread, as in a training worker: the cost of a step on one core (on this
    # shared 2-core machine a second BLAS thread mostly waits for the other jobs).
    with threadpool_limits(1):
        return _run()


def _run() -> list[Row]:
    rng = np.random.default_rng(0)
    net = Net(SIZES)
    rules = rng.uniform(-1, 1, (net.n_neurons, 5))
    obs = rng.normal(size=SIZES[0])
    weights = [rng.uniform(-0.1, 0.1, (a, b)) for a, b in zip(SIZES[:-1], SIZES[1:], strict=True)]

    plain = _plain_forward(weights)
    nchl = wnchl.make_policy("nchl", SIZES, rules, eta=0.0).controller()  # η=0: weights stay put
    nchl.reset()
    wn = wnchl.make_policy("wnchl", SIZES, rules * 0.1, mw=2).controller()
    wn.reset()
    wn.step(obs)
    wn.step(obs)  # window full
    # Interleaved rounds, ratios per round: a load change on this shared machine hits
    # numerator and denominator alike. Medians over rounds.
    naive_step = _naive_wnchl(wn)
    rounds = {"plain": [], "nchl": [], "wnchl": [], "naive": []}
    for _ in range(7):
        rounds["plain"].append(median_time(lambda: plain(obs), repeat=3))
        rounds["nchl"].append(median_time(lambda: nchl.step(obs), repeat=3))
        rounds["wnchl"].append(median_time(lambda: wn.step(obs), repeat=3))
        rounds["naive"].append(median_time(naive_step, repeat=3))
    t = {k: np.array(v) for k, v in rounds.items()}
    t_plain = float(np.median(t["plain"]))
    r_nchl = float(np.median(t["nchl"] / t["plain"]))
    r_wn = float(np.median(t["wnchl"] / t["plain"]))
    r_naive = float(np.median(t["naive"] / t["plain"]))
    r_naive_wn = float(np.median(t["naive"] / t["wnchl"]))

    p = 40
    pols = [
        wnchl.make_policy("nchl", SIZES, rng.uniform(-1, 1, rules.shape), eta=0.0) for _ in range(p)
    ]
    single32 = pols[0].controller(np.float32)
    single32.reset()
    obs32 = obs.astype(np.float32)
    batch = wnchl.batch_controller(pols, np.float32)
    batch.reset()
    obs_b = np.tile(obs32, (p, 1))
    # The floor of a batch step: the forward pass alone over the P controllers' weights
    # (6.5 MB of float32 that no cache keeps from one step to the next).
    w_b = [np.ascontiguousarray(w, dtype=np.float32) for w in batch.weights]

    def forward_b() -> None:
        a = np.tanh(obs_b)
        for w in w_b:
            a = np.tanh(vecmat(a, w))

    # Interleaved rounds, ratio per round: a load change hits both sides alike.
    ratios, floors = [], []
    for _ in range(9):
        t_single32 = median_time(lambda: single32.step(obs32), repeat=3)
        t_batch = median_time(lambda: batch.step(obs_b), repeat=3) / p
        t_floor = median_time(forward_b, repeat=3) / p
        ratios.append(t_batch / t_single32)
        floors.append(t_floor / t_single32)
    r_batch = float(np.median(ratios))
    r_floor = float(np.median(floors))

    low, dense, naive = macs(SIZES, 2)
    return [
        Row("models", "plain forward 28-256-128-8 (f64)", t_plain * 1e6, "us"),
        Row("models", "NcHL step / plain forward", r_nchl, "x", "<= 8", r_nchl <= 8),
        Row("models", "WNcHL Mw=2 step / plain forward", r_wn, "x", "<= 5", r_wn <= 5),
        Row("models", "naive WNcHL rebuild / plain forward", r_naive, "x"),
        Row("models", "naive rebuild / low-rank WNcHL (time)", r_naive_wn, "x"),
        Row("models", "MACs/step low-rank WNcHL Mw=2 (structured)", low, ""),
        Row("models", "MACs/step low-rank WNcHL Mw=2 (numpy dense-8)", dense, ""),
        Row("models", "MACs/step naive rebuild Mw=2", naive, ""),
        Row("models", "MAC ratio naive / low-rank", naive / low, "x", "~30"),
        Row(
            "models",
            "batched P=40 f32 NcHL per-ctrl / single f32",
            r_batch,
            "x",
            "<= 0.5",
            r_batch <= 0.5,
        ),
        Row("models", "batched P=40 f32 plain forward per-ctrl / single", r_floor, "x"),
    ]
