"""Generated C on the host, ant-high (28-256-128-8): C vs numpy per step, and the C models.

C vs numpy: NcHL and WNcHL (M_w = 2), float64 and float32. Each round times, side by
side, the C step (inside C, bench.ctimer: the shipped host build, ``-O2
-ffp-contract=off`` for the x86-64 baseline, i.e. SSE2) and the Python controller's step
(numpy; OpenBLAS limited to one thread, as the C uses one core), both as the 10th
percentile of single steps over ~30 ms, over the same cycle of observations; the ratio
is taken per round, and the row is its median over ROUNDS interleaved rounds (the
printout adds the range). OpenBLAS picks AVX-512 kernels at run time on this machine,
so the same C built with ``-march=native`` is timed too, for information (no target).
Targets: NcHL C <= 1.5x numpy, WNcHL C <= numpy.

Also, in C float32 as before: WNcHL M_w = 2 (low-rank identity) vs NcHL (stored weights)
vs a naive WNcHL that rebuilds every weight from the window (>= 10x and >= 20x: their
multiply-add counts differ by ~30x), and sizeof(state) of all three.

Rules: U(-1, 1), η ~ U(0, 1e-4) per neuron and W⁰ ~ U(-0.1, 0.1), so NcHL's weights
(and the tanh arguments, whose cost varies) stay in one regime through the run.
"""

from __future__ import annotations

import itertools

import numpy as np
from threadpoolctl import threadpool_limits
from wnchl.codegen.generate import generate

import wnchl
from bench.common import Row, low_time
from bench.ctimer import c_timer
from wnchl.cbridge import OPT, STRICT
from wnchl.export import memory_report, to_cmodel

SECTION = "codegen"
SIZES = (28, 256, 128, 8)
ROUNDS = 9
NATIVE = STRICT + OPT + ("-march=native",)
TARGET = {"nchl": 1.5, "wnchl": 1.0}  # C / numpy per step


def _policy(model: str) -> wnchl.Policy:
    rng = np.random.default_rng(7)
    rules = rng.uniform(-1, 1, (sum(SIZES), 5))
    rules[:, 0] = rng.uniform(0.0, 1e-4, sum(SIZES))  # small η: the weights stay tame
    kw = {"mw": 2} if model == "wnchl" else {"w0": "uniform", "seed": 7}
    return wnchl.make_policy(model, SIZES, rules, task="ant-high", **kw)


def _observations() -> np.ndarray:
    return np.random.default_rng(1).normal(scale=0.5, size=(64, SIZES[0]))


def _numpy_timer(policy: wnchl.Policy, dtype: str, obs: np.ndarray):
    ctrl = policy.controller(np.dtype(dtype).type)
    ctrl.reset()
    cycle = itertools.cycle(obs)
    for _ in range(8):
        ctrl.step(next(cycle))
    return lambda: low_time(lambda: ctrl.step(next(cycle)))


def run() -> list[Row]:
    obs = _observations()
    pol = {m: _policy(m) for m in ("nchl", "wnchl")}
    cases = [(m, d) for m in ("nchl", "wnchl") for d in ("float64", "float32")]
    timers = {}
    for m, d in cases:
        tag = f"{m}{d[-2:]}"
        timers[("c", m, d)] = c_timer(pol[m], dtype=d, obs=obs, name=f"cg_{tag}")
        timers[("native", m, d)] = c_timer(
            pol[m], dtype=d, obs=obs, name=f"cgn_{tag}", flags=NATIVE
        )
        timers[("numpy", m, d)] = _numpy_timer(pol[m], d, obs)
    timers[("naive", "wnchl", "float32")] = c_timer(
        pol["wnchl"], dtype="float32", obs=obs, name="cg_naive", variant="naive"
    )
    samples: dict[tuple[str, str, str], list[float]] = {k: [] for k in timers}
    with threadpool_limits(1):
        for _ in range(ROUNDS):
            for k, timer in timers.items():
                samples[k].append(timer())
    t = {k: np.array(v) for k, v in samples.items()}
    med = {k: float(np.median(v)) for k, v in t.items()}

    rows = []
    print(f"  C vs numpy per step, ant-high, median [range] of {ROUNDS} interleaved rounds")
    for m, d in cases:
        what = f"{'NcHL' if m == 'nchl' else 'WNcHL M_w=2'} {d}"
        r = t[("c", m, d)] / t[("numpy", m, d)]
        rn = t[("native", m, d)] / t[("numpy", m, d)]
        print(
            f"  {what:<20} C {med[('c', m, d)] * 1e6:7.1f} us  numpy "
            f"{med[('numpy', m, d)] * 1e6:7.1f} us  C/numpy {np.median(r):.2f} "
            f"[{r.min():.2f}-{r.max():.2f}]  -march=native {np.median(rn):.2f} "
            f"[{rn.min():.2f}-{rn.max():.2f}]",
            flush=True,
        )
        lim = TARGET[m]
        rows.append(
            Row(
                SECTION,
                f"C/numpy step, {what}",
                float(np.median(r)),
                "x",
                f"<= {lim}",
                bool(np.median(r) <= lim),
            )
        )
        rows.append(
            Row(SECTION, f"C/numpy step, {what}, C -march=native", float(np.median(rn)), "x")
        )

    t_w, t_n = t[("c", "wnchl", "float32")], t[("c", "nchl", "float32")]
    r_n = float(np.median(t_n / t_w))
    r_r = float(np.median(t[("naive", "wnchl", "float32")] / t_w))
    mem = {
        v: memory_report(cm, generate(cm))
        for v, cm in (
            ("wnchl", to_cmodel(pol["wnchl"], name="m_wnchl", dtype="float32")),
            ("nchl", to_cmodel(pol["nchl"], name="m_nchl", dtype="float32")),
            (
                "naive",
                to_cmodel(pol["wnchl"], name="m_naive", dtype="float32", variant="naive"),
            ),
        )
    }
    rows += [
        Row(SECTION, "ant-high C step float32, WNcHL M_w=2", float(np.median(t_w)) * 1e6, "us"),
        Row(SECTION, "ant-high C step float32, NcHL", float(np.median(t_n)) * 1e6, "us"),
        Row(
            SECTION,
            "ant-high C step float32, naive WNcHL rebuild",
            med[("naive", "wnchl", "float32")] * 1e6,
            "us",
        ),
        Row(SECTION, "speedup WNcHL vs NcHL (C float32)", r_n, "x", ">= 10", r_n >= 10),
        Row(SECTION, "speedup WNcHL vs naive rebuild (C float32)", r_r, "x", ">= 20", r_r >= 20),
        Row(SECTION, "state bytes WNcHL M_w=2", float(mem["wnchl"].state_bytes or 0), "B"),
        Row(SECTION, "state bytes NcHL", float(mem["nchl"].state_bytes or 0), "B"),
        Row(SECTION, "state bytes naive WNcHL", float(mem["naive"].state_bytes or 0), "B"),
        Row(
            SECTION,
            "rule bytes WNcHL (NcHL adds its W0 table)",
            float(mem["wnchl"].rule_bytes),
            "B",
        ),
    ]
    return rows
