"""The experiments' figures (matplotlib, an optional extra: ``pip install 'wnchl[plot]'``).

Every function takes plain arrays / dicts (what the experiment also writes to
JSON) and a path, and writes one PNG.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError

COLORS = {
    "HL": "#1f77b4",
    "NcHL": "#d95f02",
    "WNcHL": "#1b9e77",
    "WNcHL trained": "#1b9e77",
    "WNcHL converted": "#a6dba0",  # the same rules, never trained as WNcHL
    "HL-Random": "#7570b3",
    "NcHL-Random": "#8c564b",
}
DPI = 100


def pyplot() -> Any:
    """matplotlib.pyplot on the headless Agg backend, or a one-line WnchlError."""
    try:
        import matplotlib
    except ImportError:
        raise WnchlError("figures need matplotlib: pip install 'wnchl[plot]'") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    pyplot().close(fig)
    return path


def _fitness_label(task: str) -> str:
    """The axis label of a task's fitness, with its unit (``Task.fitness_label``)."""
    from wnchl.tasks.base import make_task

    try:
        return make_task(task).fitness_label
    except WnchlError:  # a task this process cannot build: its name, no unit claimed
        return f"{task} fitness"


def _title_and_legend(fig: Any, ax: Any, title: str) -> None:
    """Suptitle on top; the legend inside the first axes (constrained layout)."""
    if title:
        fig.suptitle(title, fontsize=11)
    ax.legend(fontsize=8, frameon=True, framealpha=0.8, loc="best")


def _band(ax: Any, y: np.ndarray, label: str, color: str | None = None) -> None:
    """Mean ± std over runs (rows) against generation."""
    y = np.atleast_2d(y)
    m, s = y.mean(0), y.std(0)
    x = np.arange(y.shape[1])
    c = color or COLORS.get(label)
    ax.plot(x, m, color=c, label=label, lw=1.6)
    ax.fill_between(x, m - s, m + s, color=c, alpha=0.25, lw=0)


def curve_grid(
    panels: dict[str, dict[str, np.ndarray]],
    path: Path,
    *,
    ylabel: str,
    ncols: int = 2,
    title: str = "",
) -> Path:
    """One panel per key (e.g. task): best-so-far curves, mean ± std over runs, per model."""
    plt = pyplot()
    n = len(panels)
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(4.2 * ncols, 2.8 * nrows), squeeze=False, layout="constrained"
    )
    for ax, (name, models) in zip(axes.flat, panels.items(), strict=False):
        for label, y in models.items():
            _band(ax, y, label)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        ax.set_xlabel("generation")
        ax.set_ylabel(ylabel)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    _title_and_legend(fig, axes.flat[0], title)
    return _save(fig, path)


# What each p-value printed over a pair of boxes means (the figure says it, not only the text).
P_NOTES = {
    "TOST p": "TOST p: equivalence test, H0 = the two means differ by more than 10 % of their "
    "pooled mean; p < 0.05 shows equivalence, a large p does not show a difference.",
    "MWU p": "MWU p: Mann-Whitney U test, H0 = both models' scores come from one "
    "distribution; p < 0.05 shows a difference.",
}


def boxes(
    groups: Mapping[str, Mapping[str, Sequence[float] | np.ndarray]],
    pvalues: Mapping[str, float | None],
    path: Path,
    *,
    ylabel: str,
    ptitle: str = "p",
    title: str = "",
) -> Path:
    """Box plots of final scores, two (or more) models per group, a p-value above each group
    and, under the figure, what the p-value tests (:data:`P_NOTES`)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(4.0, 1.5 * len(groups) + 1.0), 3.2))
    pos, ticks = 1.0, []
    labels_seen: dict[str, Any] = {}
    top = -np.inf
    for gname, models in groups.items():
        xs = []
        for label, vals in models.items():
            v = np.asarray(vals, dtype=float)
            bp = ax.boxplot(
                [v], positions=[pos], widths=0.7, patch_artist=True, medianprops={"color": "black"}
            )
            bp["boxes"][0].set_facecolor(COLORS.get(label, "grey"))
            labels_seen.setdefault(label, bp["boxes"][0])
            # Points in the box's colour: a group of one run has no visible box.
            ax.scatter(
                np.full(v.size, pos),
                v,
                s=18,
                color=COLORS.get(label, "grey"),
                edgecolors="black",
                linewidths=0.6,
                zorder=3,
            )
            top = max(top, float(v.max()))
            xs.append(pos)
            pos += 1.0
        ticks.append((float(np.mean(xs)), gname, xs))
        pos += 0.6
    lo, hi = ax.get_ylim()
    span = hi - lo
    for (x, _name, _), p in zip(ticks, [pvalues.get(t[1]) for t in ticks], strict=True):
        if p is not None:
            ax.text(x, hi + 0.03 * span, f"{ptitle}={p:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_ylim(lo, hi + 0.15 * span)
    ax.set_xticks([t[0] for t in ticks], [t[1].replace("-", "\n", 1) for t in ticks], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(  # beside the axes: tick labels of any height stay clear of it
        list(labels_seen.values()),
        list(labels_seen),
        loc="center left",
        bbox_to_anchor=(1.0, 0.5),
        frameon=False,
    )
    if title:
        ax.set_title(title, fontsize=10)
    note = P_NOTES.get(ptitle)
    if note:
        import textwrap

        fig.text(
            0.01, -0.02, textwrap.fill(note, 110), fontsize=7, ha="left", va="top", color="0.3"
        )
    fig.tight_layout()
    return _save(fig, path)


def score_curves(
    groups: dict[str, dict[str, Any]],
    path: Path,
    *,
    title: str = "",
    refs: Mapping[str, tuple[float, str]] | None = None,
) -> Path:
    """Test score vs evaluations, mean ± std over seeds: one panel per (task, net), one
    line per arm. ``groups``: as :func:`wnchl.experiments.learning.collect` returns.
    ``refs``: per panel ("task net"), a horizontal reference line (value, label)."""
    import textwrap

    plt = pyplot()
    panels: dict[str, list[dict[str, Any]]] = {}
    for g in groups.values():
        if any(g["seeds"].values()):  # runs not started yet are in the report's table
            panels.setdefault(f"{g['task']} {g['model']}", []).append(g)
    if not panels:
        fig, ax = plt.subplots(figsize=(5.2, 2.0))
        ax.text(0.5, 0.5, "no test marks yet", ha="center", va="center")
        ax.set_axis_off()
        if title:
            fig.suptitle(title, fontsize=11)
        return _save(fig, path)
    n = len(panels)
    ncols = min(2, n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(5.2 * ncols, 3.4 * nrows), squeeze=False, layout="constrained"
    )
    cmap = plt.get_cmap("tab10")
    for ax, (name, gs) in zip(axes.flat, panels.items(), strict=False):
        for i, g in enumerate(gs):
            by_mark: dict[int, list[float]] = {}
            for recs in g["seeds"].values():
                for r in recs:
                    by_mark.setdefault(int(r["mark"]), []).append(float(r["mean"]))
            if not by_mark:
                continue
            x = np.array(sorted(by_mark))
            m = np.array([np.mean(by_mark[k]) for k in x])
            s = np.array([np.std(by_mark[k]) for k in x])
            c = cmap(i % 10)
            runs = sum(1 for recs in g["seeds"].values() if recs)
            label = f"{g['arm']} ({runs} run{'s' if runs != 1 else ''})"
            ax.plot(x, m, color=c, lw=1.6, marker=".", label=label)
            ax.fill_between(x, m - s, m + s, color=c, alpha=0.2, lw=0)
        if refs and name in refs:
            value, label = refs[name]
            ax.axhline(value, color="0.4", ls="--", lw=1, label=label)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("evaluations (episodes)")
        ylabel = textwrap.fill(f"test score: {_fitness_label(gs[0]['task'])}", 34)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, frameon=True, framealpha=0.8, loc="best")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def approx_trend(panels: dict[str, dict[str, Any]], path: Path) -> Path:
    """RQ2: F_WNcHL / F_NcHL (mean ± std over runs) and memory ratio against M_w."""
    plt = pyplot()
    from matplotlib.ticker import NullFormatter

    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 3.2), squeeze=False)
    for ax, (name, d) in zip(axes.flat, panels.items(), strict=True):
        mw = np.asarray(d["mw"], dtype=float)
        r = np.asarray(d["ratio"], dtype=float)  # (runs, len(mw))
        m, s = np.nanmean(r, 0), np.nanstd(r, 0)
        c = COLORS["WNcHL"]
        ax.plot(mw, m, "o-", color=c, ms=3, label="performance ratio")
        ax.fill_between(mw, m - s, m + s, color=c, alpha=0.25, lw=0)
        ax.axhline(1.0, color="grey", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_xticks(mw, [str(int(v)) for v in mw], fontsize=7)
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("$M_w$")
        ax.set_ylabel("$F_{WNcHL} / F_{NcHL}$ (ratio of test scores)", color=c)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        ax2 = ax.twinx()
        ax2.plot(mw, d["memory_ratio"], "k--", lw=1.2, label="memory ratio $M_w N / W$")
        ax2.set_ylabel("memory ratio $M_w N / W$")
        ax2.set_yscale("log")
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = ax2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=7, frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def pca_trajectories(
    panels: dict[str, dict[str, np.ndarray]],
    path: Path,
    title: str = "",
    *,
    explained: Mapping[str, Sequence[float]] | None = None,
) -> Path:
    """RQ3: for each layer (column) the mean 2-D PCA trajectory of each model against step.

    ``panels[layer][model]`` is a (T, 2) array; row 0 of the figure is PC 1, row 1 PC 2.
    ``explained[layer]``: the fraction of the layer's variance each PC explains (axis labels).
    """
    plt = pyplot()
    n = len(panels)
    fig, axes = plt.subplots(
        2, n, figsize=(4.0 * n, 4.6), squeeze=False, sharex=True, layout="constrained"
    )
    for j, (layer, models) in enumerate(panels.items()):
        for label, traj in models.items():
            t = np.arange(traj.shape[0])
            for i in range(2):
                axes[i, j].plot(
                    t, traj[:, i], color=COLORS.get(label), lw=1.2, label=label, alpha=0.9
                )
        axes[0, j].set_title(layer, fontsize=10)
        axes[1, j].set_xlabel("control step")
        for i in range(2):
            axes[i, j].grid(alpha=0.3)
            ev = (explained or {}).get(layer)
            share = f" ({100 * ev[i]:.0f} % of variance)" if ev is not None else ""
            axes[i, j].set_ylabel(f"PC {i + 1}{share}", fontsize=8)
    _title_and_legend(fig, axes[0, 0], title)
    return _save(fig, path)


def memory_bars(rows: list[dict[str, Any]], path: Path, chips: Sequence[Any]) -> Path:
    """What each export keeps where, against real chips: the state (RAM, left) and the
    rule tables (flash, right) of HL / NcHL / WNcHL for each Table 1 network, float32, as
    measured (``sizeof`` of the state struct, the constant tables' bytes). A dot marks the
    state with Q7 (int8) stored activations on AVR. ``chips``: targets whose RAM and
    flash are drawn as lines (:data:`wnchl.targets.TARGETS` entries)."""
    plt = pyplot()
    nets = list(dict.fromkeys(r["network"] for r in rows))
    models = list(dict.fromkeys(r["model"] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 4.6), layout="constrained")
    w = 0.8 / len(models)
    styles = ("--", ":", "-.")
    panels = (
        (axes[0], "state_bytes", "ram", "state: RAM (B, log scale)", "RAM"),
        (axes[1], "rule_bytes", "flash", "rule tables: flash (B, log scale)", "flash"),
    )
    for ax, key, limit, ylabel, what in panels:
        for k, model in enumerate(models):
            x = np.arange(len(nets)) + (k - (len(models) - 1) / 2) * w
            vals = [
                next(r[key] for r in rows if r["network"] == n and r["model"] == model) or 0
                for n in nets
            ]
            ax.bar(x, vals, w, color=COLORS.get(model.split(" ")[0]), label=model)
            if key == "state_bytes":
                q7 = [
                    next(
                        r.get("state_bytes_q7_avr")
                        for r in rows
                        if r["network"] == n and r["model"] == model
                    )
                    for n in nets
                ]
                ax.scatter(
                    x,
                    q7,
                    s=14,
                    color="black",
                    zorder=3,
                    label="state with Q7 activations (AVR)" if k == 0 else None,
                )
        for chip, ls in zip(chips, styles, strict=False):
            size = getattr(chip, limit)
            name = re.sub(r",[^()]*\)$", ")", chip.board)  # no clock: "ATmega328P (Arduino Uno)"
            ax.axhline(size, color="grey", ls=ls, lw=1, label=f"{name}: {size / 1024:g} KiB {what}")
        ax.set_yscale("log")
        ax.set_xticks(
            np.arange(len(nets)),
            [n.replace("vsr-", "").replace("-", "\n") for n in nets],
            fontsize=8,
        )
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(
            frameon=False, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2
        )
    axes[0].set_title("mutable state: must fit the chip's RAM", fontsize=10)
    axes[1].set_title("rules (constant): must fit the chip's flash", fontsize=10)
    return _save(fig, path)
