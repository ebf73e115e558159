"""``wnchl plot`` of portfolio runs (``wnchl train --portfolio K``, the pair and race
recipes): one panel a portfolio, every search's held-out test curve against its own
evaluations, the pick (its validation means, at the race's cut or at the end) and the
picked search's last held-out score. An unfinished portfolio draws what is on disk."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError


def portfolio_data(root: str | Path) -> dict[str, Any]:
    """{"label", "race_at", "searches": [(x, test means)], "picked" (index or None),
    "validation" (each search's mean, or None), "pick_episodes", "unit"} from the
    directory's files."""
    from wnchl import portfolio
    from wnchl.commands.plot import fitness_unit
    from wnchl.heldout import read_scores
    from wnchl.rundir import RunDirError

    root = Path(root)
    try:
        manifest = portfolio.read_manifest(root)
    except RunDirError as exc:
        raise WnchlError(str(exc)) from None
    raw = manifest.get("config")
    cfg: dict[str, Any] = raw if isinstance(raw, dict) else {}
    searches = []
    for i in range(manifest["searches"]):
        scores = read_scores(portfolio.search_dir(root, i))
        marks = sorted(scores)
        searches.append(
            (np.array(marks, dtype=float), np.array([scores[m]["mean"] for m in marks]))
        )
    if not any(len(x) for x, _ in searches):
        raise WnchlError(f"{root}: no search has a held-out test mark yet")
    picked: int | None = None
    validation: list[float] | None = None
    for name in (portfolio.PICK, portfolio.CUT):  # the final pick, else a race's cut
        path = root / name
        if path.is_file():
            try:
                made = json.loads(path.read_text(encoding="utf-8"))
                picked = made["picked_index"]
                validation = [float(v["mean"]) for v in made["policies"]]
                k = manifest["searches"]
                ok = isinstance(picked, int) and 0 <= picked < k and len(validation) == k
            except (OSError, ValueError, KeyError, TypeError):
                ok = False
            if not ok:
                raise WnchlError(f"{path}: unreadable pick")
            break
    model = cfg.get("model", "?") + (f" mw={cfg['mw']}" if cfg.get("mw") else "")
    race = manifest.get("race_at")
    kind = (
        f"race of {manifest['searches']} at {race}" if race else f"best of {manifest['searches']}"
    )
    return {
        "label": f"{cfg.get('task', '?')} {model}, {kind}, seed {manifest['seed']}",
        "race_at": race,
        "searches": searches,
        "picked": picked,
        "validation": validation,
        "pick_episodes": manifest["pick_episodes"],
        "unit": fitness_unit(cfg) if cfg.get("task") else "fitness",
    }


def draw(ax: Any, data: dict[str, Any]) -> None:
    """One portfolio's panel on a matplotlib axis."""
    picked, val = data["picked"], data["validation"]
    for i, (x, y) in enumerate(data["searches"]):
        mine = i == picked
        (line,) = ax.plot(
            x, y, marker="o", markersize=3, linewidth=2.2 if mine else 1.0,
            alpha=1.0 if mine or picked is None else 0.55,
            label=f"search{i}" + (" (picked)" if mine else ""),
        )  # fmt: skip
        if val is not None:  # its validation mean where the pick was made
            at = data["race_at"] or (x[-1] if len(x) else 0)
            ax.plot([at], [val[i]], marker="D", markersize=6, color=line.get_color(),
                    markeredgecolor="black", linestyle="none")  # fmt: skip
        if mine and len(x):
            ax.annotate(f"{y[-1]:.0f}", (x[-1], y[-1]), textcoords="offset points",
                        xytext=(4, 4), fontsize=8, fontweight="bold")  # fmt: skip
    if data["race_at"]:
        ax.axvline(data["race_at"], color="grey", linestyle="--", linewidth=1)
    ax.set_title(data["label"], fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, title=f"◆ validation, {data['pick_episodes']} episodes", title_fontsize=7)


def figure(dirs: list[str], out: Path, title: str | None) -> str:
    """Draw every portfolio of ``dirs`` (one panel each) to ``out``; the summary line."""
    from matplotlib.ticker import MaxNLocator

    from wnchl.commands.plot import check_image_format
    from wnchl.experiments.plots import pyplot
    from wnchl.tasks.base import fitness_label

    panels = [portfolio_data(d) for d in dirs]
    plt = pyplot()
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.8 * rows), dpi=120, squeeze=False)
    try:
        check_image_format(fig, out)
        for ax, data in zip(axes.flat, panels, strict=False):
            draw(ax, data)
            ax.set_xlabel("the search's evaluations (episodes)")
            ax.set_ylabel(f"held-out test mean\n{fitness_label(data['unit'])}", fontsize=8)
            ax.xaxis.set_major_locator(MaxNLocator(nbins=6, integer=True))
        for ax in list(axes.flat)[len(panels) :]:
            ax.set_visible(False)
        if title:
            fig.suptitle(title)
        fig.tight_layout()
        fig.savefig(out)
    finally:
        plt.close(fig)
    return f"wrote {out} ({len(panels)} portfolio(s), one panel each)"
