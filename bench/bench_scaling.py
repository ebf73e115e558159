"""How step time grows with the work: M_w (1 ... 1000) and hidden width (64 ... 1024).

Every point is a median over interleaved rounds (all points timed once per round), so a
load change on this shared machine hits the whole curve alike; within a round a point
is the 10th percentile of single steps (bench.common.low_time: drops preempted steps).
The fitted log-log exponent over the upper part of each sweep is printed beside the
ideal: 1 for M_w (WNcHL's work is O(M_w·N)), 2 for NcHL's width (O(W) = O(h²)) and 1 for
WNcHL's (O(N)).

Implementations plug in through IMPLEMENTATIONS: for each model a function
``(sizes, mw, batch) -> timer`` that builds a warm controller and returns a zero-argument
callable giving one measurement of seconds per step (per controller for a batch).
``python``: the numpy models; ``c``: the generated C, float64, timed inside C
(bench.ctimer, same statistic) with the host build flags. Each gets the same rows and
plot curves.

``python -m bench.bench_scaling --plot docs/figures/scaling.png`` also draws the figure
(and writes the medians beside it as JSON).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

import wnchl
from bench.common import Row, low_time
from bench.ctimer import c_timer
from wnchl.nets import Net

SECTION = "scaling"
ANT_HIGH = (28, 256, 128, 8)
MW_SWEEP = (1, 2, 4, 8, 16, 32, 64, 97, 128, 256, 512, 1000)  # 97 = W/N of ant-high
MW_FIT = (128, 1000)  # fit range: the window's work dominates the fixed per-step cost
WIDTHS = (64, 128, 256, 512, 1024)
WIDTH_FIT = (256, 1024)
WIDTH_MWS = (2, 64)  # the paper's window, and one whose work dominates the fixed cost
BATCH = 8  # batched M_w sweep: per-controller time of a batch of this many
ROUNDS = 5

Timer = Callable[[], float]
Prepare = Callable[[tuple[int, ...], "int | None", int], Timer]


def width_net(h: int) -> tuple[int, ...]:
    return (28, h, h, 8)


def _setup(model: str, sizes: tuple[int, ...], mw: int | None, batch: int):
    """One point's policies, observations and starting window (WNcHL), the same draws for
    every implementation."""
    rng = np.random.default_rng(0)
    net = Net(sizes)
    shape = net.table_shape(model)
    # η = 0 keeps NcHL's weights (and so its cost) steady; WNcHL starts from a full
    # window of random activations (the state after M_w steps, without the M_w steps).
    scale = [0.0, 1, 1, 1, 1] if model == "nchl" else [0.1, 1, 1, 1, 1]
    policies = [
        wnchl.make_policy(model, sizes, rng.uniform(-1, 1, shape) * scale, mw=mw)
        for _ in range(batch)
    ]
    obs = rng.normal(size=(sizes[0],) if batch == 1 else (batch, sizes[0]))
    window = None
    if model == "wnchl":
        assert mw is not None
        window = rng.uniform(
            -1, 1, (mw, net.n_neurons) if batch == 1 else (batch, mw, net.n_neurons)
        )
    return policies, obs, window


def _python(model: str) -> Prepare:
    def prepare(sizes: tuple[int, ...], mw: int | None, batch: int) -> Timer:
        policies, obs, window = _setup(model, sizes, mw, batch)
        ctrl = policies[0].controller() if batch == 1 else wnchl.batch_controller(policies)
        ctrl.reset()
        if window is not None:
            ctrl.load_window(window)
        ctrl.step(obs)
        return lambda: low_time(lambda: ctrl.step(obs)) / batch

    return prepare


def _c(model: str) -> Prepare:
    """The generated C (float64, the host build), timed inside C (bench.ctimer). A batch
    is ``batch`` states of the first policy's export stepped in turn (a C controller has
    no batched form: the per-controller time of several states sharing the cores' caches)."""

    def prepare(sizes: tuple[int, ...], mw: int | None, batch: int) -> Timer:
        policies, obs, window = _setup(model, sizes, mw, batch)
        name = f"sc_{model}_{'_'.join(map(str, sizes))}_{mw or 0}_{batch}"
        first_obs = obs if batch == 1 else obs[0]
        first_window = window if window is None or batch == 1 else window[0]
        timer = c_timer(policies[0], batch=batch, obs=first_obs, plastic=first_window, name=name)
        timer()  # warm
        return timer

    return prepare


# implementation -> model -> prepare(sizes, mw, batch)
IMPLEMENTATIONS: dict[str, dict[str, Prepare]] = {
    "python": {"nchl": _python("nchl"), "wnchl": _python("wnchl")},
    "c": {"nchl": _c("nchl"), "wnchl": _c("wnchl")},
}


def fit_exponent(xs: list[float], ts: list[float], lo: float, hi: float) -> float:
    """Slope of log t against log x over lo <= x <= hi (least squares)."""
    pts = [(x, t) for x, t in zip(xs, ts, strict=True) if lo <= x <= hi]
    lx, lt = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(lx, lt, 1)[0])


def sweep(impl: str) -> dict[str, dict[str, float]]:
    """Median seconds per step of every point, keyed by curve then x (as a string).

    One BLAS thread, as in a training worker and as the C runs: on this shared 2-core
    machine a second BLAS thread made the large NcHL steps erratic (up to 50x)."""
    with threadpool_limits(1):
        return _sweep(impl)


def _sweep(impl: str) -> dict[str, dict[str, float]]:
    models = IMPLEMENTATIONS[impl]
    points: dict[tuple[str, int], Timer] = {}
    for mw in MW_SWEEP:
        points[("wnchl_mw", mw)] = models["wnchl"](ANT_HIGH, mw, 1)
        points[("wnchl_mw_batch", mw)] = models["wnchl"](ANT_HIGH, mw, BATCH)
    points[("nchl_mw", 0)] = models["nchl"](ANT_HIGH, None, 1)
    points[("nchl_mw_batch", 0)] = models["nchl"](ANT_HIGH, None, BATCH)
    for h in WIDTHS:
        points[("nchl_width", h)] = models["nchl"](width_net(h), None, 1)
        for mw in WIDTH_MWS:
            points[(f"wnchl{mw}_width", h)] = models["wnchl"](width_net(h), mw, 1)
    samples: dict[tuple[str, int], list[float]] = {k: [] for k in points}
    for _ in range(ROUNDS):
        for k, timer in points.items():
            samples[k].append(timer())
    out: dict[str, dict[str, float]] = {}
    for (curve, x), ts in samples.items():
        out.setdefault(curve, {})[str(x)] = float(np.median(ts))
    return out


def rows_for(impl: str, res: dict[str, dict[str, float]]) -> list[Row]:
    def curve(name: str) -> tuple[list[float], list[float]]:
        xs = sorted(res[name], key=float)
        return [float(x) for x in xs], [res[name][x] for x in xs]

    rows = []
    crossover = max(m for m in MW_SWEEP if m <= Net(ANT_HIGH).n_synapses / Net(ANT_HIGH).n_neurons)
    for tag, label in (("", "single"), ("_batch", f"batched P={BATCH}")):
        xs, ts = curve(f"wnchl_mw{tag}")
        t = dict(zip(xs, ts, strict=True))
        nchl = res[f"nchl_mw{tag}"]["0"]
        r = t[128] / t[16]
        k = fit_exponent(xs, ts, *MW_FIT)
        worst = max(t[m] / nchl for m in MW_SWEEP if m <= crossover)
        rows += [
            Row(
                SECTION,
                f"{impl} WNcHL t(Mw=128)/t(16), ant-high f64 {label}",
                r,
                "x",
                "<= 9",
                r <= 9,
            ),
            Row(
                SECTION,
                f"{impl} WNcHL Mw exponent (fit {MW_FIT[0]}..{MW_FIT[1]}) {label}",
                k,
                "",
                "ideal 1",
            ),
            Row(
                SECTION,
                f"{impl} WNcHL/NcHL max over Mw <= {crossover} (= W/N) {label}",
                worst,
                "x",
                "<= 1",
                worst <= 1,
            ),
        ]
    for model, ideal in (("nchl", 2), *((f"wnchl{mw}", 1) for mw in WIDTH_MWS)):
        xs, ts = curve(f"{model}_width")
        k = fit_exponent(xs, ts, *WIDTH_FIT)
        what = "NcHL" if model == "nchl" else f"WNcHL Mw={model[5:]}"
        rows.append(
            Row(
                SECTION,
                f"{impl} {what} width exponent (28-h-h-8, fit {WIDTH_FIT[0]}..{WIDTH_FIT[1]})",
                k,
                "",
                f"ideal {ideal}",
            )
        )
    return rows


def print_table(impl: str, res: dict[str, dict[str, float]]) -> None:
    print(f"-- {impl}: µs per step (median of {ROUNDS} interleaved rounds)")
    print(f"   M_w      WNcHL  WNcHL/ctrl(P={BATCH})")
    for mw in MW_SWEEP:
        a, b = res["wnchl_mw"][str(mw)], res["wnchl_mw_batch"][str(mw)]
        print(f"   {mw:5d} {a * 1e6:9.1f} {b * 1e6:12.1f}")
    print(f"   NcHL  {res['nchl_mw']['0'] * 1e6:9.1f} {res['nchl_mw_batch']['0'] * 1e6:12.1f}")
    print("   width      NcHL" + "".join(f"  WNcHL(Mw={mw})" for mw in WIDTH_MWS))
    for h in WIDTHS:
        ts = [res["nchl_width"][str(h)]] + [res[f"wnchl{mw}_width"][str(h)] for mw in WIDTH_MWS]
        print(f"   {h:5d}" + "".join(f" {t * 1e6:9.1f}" + " " * 5 for t in ts))


def run() -> list[Row]:
    rows = []
    for impl in IMPLEMENTATIONS:
        res = sweep(impl)
        print_table(impl, res)
        rows += rows_for(impl, res)
    return rows


def plot(results: dict[str, dict[str, dict[str, float]]], out: Path) -> None:
    from wnchl.experiments.plots import pyplot

    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"python": "-", "c": "--"}
    for impl, res in results.items():
        ls = styles.get(impl, ":")
        for tag, label, color in (
            ("", "single", "C0"),
            ("_batch", f"per ctrl, batch of {BATCH}", "C1"),
        ):
            xs = sorted(res[f"wnchl_mw{tag}"], key=float)
            ax1.plot(
                [float(x) for x in xs],
                [res[f"wnchl_mw{tag}"][x] * 1e6 for x in xs],
                ls,
                marker="o",
                ms=3,
                color=color,
                label=f"{impl} WNcHL, {label}",
            )
            ax1.axhline(res[f"nchl_mw{tag}"]["0"] * 1e6, ls=ls, color=color, lw=0.8, alpha=0.6)
        curves = [("nchl", "C2")] + [(f"wnchl{mw}", f"C{3 + i}") for i, mw in enumerate(WIDTH_MWS)]
        for model, color in curves:
            xs = sorted(res[f"{model}_width"], key=float)
            what = "NcHL" if model == "nchl" else f"WNcHL M_w={model[5:]}"
            ax2.plot(
                [float(x) for x in xs],
                [res[f"{model}_width"][x] * 1e6 for x in xs],
                ls,
                marker="o",
                ms=3,
                color=color,
                label=f"{impl} {what}",
            )
    wn = Net(ANT_HIGH).n_synapses / Net(ANT_HIGH).n_neurons
    ax1.axvline(wn, color="grey", lw=0.8, ls=":")
    ax1.text(wn, ax1.get_ylim()[1], " W/N", va="top", fontsize=8, color="grey")
    first = next(iter(results.values()))
    _ideal(ax1, first["wnchl_mw"], MW_FIT, 1)
    _ideal(ax2, first["nchl_width"], WIDTH_FIT, 2)
    _ideal(ax2, first[f"wnchl{WIDTH_MWS[-1]}_width"], WIDTH_FIT, 1)
    ax1.set(
        xscale="log",
        yscale="log",
        xlabel="window M_w",
        ylabel="µs per step",
        title="ant-high 28-256-128-8, float64 (horizontal: NcHL)",
    )
    ax2.set(xscale="log", yscale="log", xlabel="hidden width h (28-h-h-8)", ylabel="µs per step")
    ax2.set_title("width, float64")
    for ax in (ax1, ax2):
        ax.legend(fontsize=7)
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)


def _ideal(ax, curve: dict[str, float], fit: tuple[int, int], k: int) -> None:
    """The ideal law t ∝ x^k, through the curve's point at the start of the fit range."""
    x0, x1 = fit
    t0 = curve[str(x0)] * 1e6
    xs = np.array([x0, x1], dtype=float)
    ax.plot(xs, t0 * (xs / x0) ** k, "k:", lw=1)
    ax.text(x1, t0 * (x1 / x0) ** k, f" ideal x^{k}", fontsize=7, va="center")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", type=Path, help="also draw the figure here (and its .json)")
    args = ap.parse_args(argv)
    results = {}
    rows = []
    for impl in IMPLEMENTATIONS:
        results[impl] = sweep(impl)
        print_table(impl, results[impl])
        rows += rows_for(impl, results[impl])
    for r in rows:
        ok = "" if r.ok is None else ("yes" if r.ok else "NO")
        print(f"{r.metric:<70} {r.value:10.4g} {r.unit:2} {r.target:>8} {ok}")
    if args.plot:
        plot(results, args.plot)
        args.plot.with_suffix(".json").write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
