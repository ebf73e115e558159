"""Several searches, one pick: ``wnchl train --portfolio K``.

On the Ant the spread of a recipe's score is between seeds (a stalled seed scores half
what a good one does), so K shorter searches and the best of them on validation episodes
can beat one long search of the same budget (docs/results.md, "Picking the final
solution"). A portfolio directory holds:

- ``portfolio.json``: K, the seed, the budget and each search's share of it;
- ``search0`` ... ``search{K-1}``: ordinary run directories. Search i is exactly the run
  ``wnchl train --seed K·seed + i --max-evals SHARE`` would make (so the runs of a study
  are portfolio searches too), where SHARE = (budget - K·pick_episodes) // K: the
  searches and the pick together spend at most the budget;
- ``pick.json`` and ``recommended.policy``: every search's recommended solution scored on
  the same ``pick_episodes`` validation episodes (:mod:`wnchl.selection`, seeds of the
  portfolio's seed), and a copy of the best one.

With ``race_at`` (``--race-at EVALS``) the portfolio is a race: each search runs to
``race_at`` evaluations only, the pick is made there (``cut.json``), and the picked search
alone goes on with what is left of the budget (its run continued: the run its seed makes
to that budget). A search's score a few thousand evaluations in ranks the searches much
as their final scores do on the Ant (docs/results.md), and a stalled search then costs
``race_at``, not a share of the budget.

Each search resumes exactly (``wnchl train --resume DIR`` continues the first unfinished
one), and the pick is a function of the searches' files, so a stop at any point loses
nothing.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wnchl.errors import ConfigError, RunDirError
from wnchl.fileio import atomic_write
from wnchl.limits import MAX_EPISODES
from wnchl.rundir import crash_point

MANIFEST = "portfolio.json"
PICK = "pick.json"
CUT = "cut.json"
FORMAT = "wnchl-portfolio"
# A config file's (a recipe's) keys for a portfolio: they describe several runs, so
# `wnchl train` takes them out before the searches' own configs are made.
KEYS = ("portfolio", "pick_episodes", "race_at")
DEFAULT_PICK_EPISODES = 10
MAX_SEARCHES = 64


@dataclass
class PortfolioResult:
    run_dir: Path
    interrupted: bool
    searches: list[Any]  # TrainResult of each search run so far
    pick: dict[str, Any] | None  # pick.json's content once every search is done
    stopped_in: Path | None = None  # the search directory an interruption stopped in


def is_portfolio(path: str | Path) -> bool:
    return (Path(path) / MANIFEST).is_file()


def search_dir(root: Path, i: int) -> Path:
    return root / f"search{i}"


def split_budget(max_evals: int | None, k: int, pick_episodes: int) -> int:
    """Each search's evaluations: the budget less the pick's episodes, shared out."""
    if isinstance(k, bool) or not isinstance(k, int) or not 2 <= k <= MAX_SEARCHES:
        raise ConfigError(f"portfolio must be an integer in [2, {MAX_SEARCHES}], got {k!r}")
    if (
        isinstance(pick_episodes, bool)
        or not isinstance(pick_episodes, int)
        or not 1 <= pick_episodes <= MAX_EPISODES
    ):
        raise ConfigError(
            f"pick_episodes must be an integer in [1, {MAX_EPISODES}], got {pick_episodes!r}"
        )
    if max_evals is None:
        raise ConfigError(
            "a portfolio shares a budget between its searches: give it as --max-evals"
        )
    share = (max_evals - k * pick_episodes) // k
    if share < 1:
        raise ConfigError(
            f"--max-evals {max_evals} leaves nothing for {k} searches after their "
            f"{k * pick_episodes} validation episodes"
        )
    return share


def check_race(max_evals: int, k: int, pick_episodes: int, race_at: Any) -> int:
    """``race_at`` checked against the budget: the picked search must have more to go on
    with than it spent before the pick."""
    if isinstance(race_at, bool) or not isinstance(race_at, int) or race_at < 1:
        raise ConfigError(f"race_at must be a positive integer, got {race_at!r}")
    left = max_evals - k * pick_episodes - (k - 1) * race_at
    if left <= race_at:
        raise ConfigError(
            f"--race-at {race_at} leaves the picked search nothing to go on with: {k} "
            f"searches of {race_at} and {k * pick_episodes} validation episodes take "
            f"{k * (race_at + pick_episodes)} of --max-evals {max_evals}"
        )
    return race_at


def _search_configs(cfg: Any, manifest: dict[str, Any]) -> list[Any]:
    k, share, root = manifest["searches"], manifest["search_evals"], Path(cfg.out)
    return [
        dataclasses.replace(
            cfg, seed=k * cfg.seed + i, max_evals=share, out=str(search_dir(root, i))
        )
        for i in range(k)
    ]


def train_portfolio(
    cfg: Any,
    k: int,
    pick_episodes: int = DEFAULT_PICK_EPISODES,
    *,
    race_at: int | None = None,
    progress: str = "auto",
) -> PortfolioResult:
    """Start a portfolio of ``k`` searches in ``cfg.out`` (``cfg``: a validated
    :class:`wnchl.train.TrainConfig` whose ``max_evals`` is the whole budget); with
    ``race_at``, a race (the module's docstring)."""
    from wnchl.train import make_config

    share = split_budget(cfg.max_evals, k, pick_episodes)
    if race_at is not None:
        share = check_race(cfg.max_evals, k, pick_episodes, race_at)
    root = Path(cfg.out)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        hint = f"; continue it with: wnchl train --resume {root}" if is_portfolio(root) else ""
        raise RunDirError(f"{root} exists and is not empty{hint}")
    manifest = {
        "format": FORMAT,
        "version": 1,
        "searches": k,
        "seed": cfg.seed,
        "max_evals": cfg.max_evals,
        "search_evals": share,
        "pick_episodes": pick_episodes,
        "search_seeds": [k * cfg.seed + i for i in range(k)],
        "race_at": race_at,
        "config": cfg.to_dict(),  # the searches' common config (a resume starts a missing one)
    }
    for sub in _search_configs(cfg, manifest):
        make_config(sub.to_dict(), source="portfolio")  # a search's config must stand alone
    crash_point()
    atomic_write(root / MANIFEST, (json.dumps(manifest, indent=2) + "\n").encode())
    return _run(root, manifest, cfg, overrides={}, progress=progress)


def read_manifest(root: Path) -> dict[str, Any]:
    path = root / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{path}: unreadable ({type(exc).__name__})") from None
    keys = ("searches", "seed", "max_evals", "search_evals", "pick_episodes")
    if (
        not isinstance(data, dict)
        or data.get("format") != FORMAT
        or any(isinstance(data.get(k), bool) or not isinstance(data.get(k), int) for k in keys)
    ):
        raise RunDirError(f"{path}: not a wnchl portfolio manifest")
    if not 2 <= data["searches"] <= MAX_SEARCHES or data["search_evals"] < 1:
        raise RunDirError(f"{path}: not a wnchl portfolio manifest (bad searches / budget)")
    race = data.get("race_at")
    if race is not None and (
        isinstance(race, bool) or not isinstance(race, int) or race != data["search_evals"]
    ):
        raise RunDirError(f"{path}: not a wnchl portfolio manifest (bad race_at)")
    return data


def resume_portfolio(
    root: str | Path, *, overrides: dict[str, Any] | None = None, progress: str = "auto"
) -> PortfolioResult:
    """Continue a portfolio: every unfinished search, then the pick. ``overrides`` may
    change how it runs (workers, backend, ...), never its budget or searches."""
    from wnchl.train import EXECUTION_KEYS, make_config

    root = Path(root)
    manifest = read_manifest(root)
    overrides = dict(overrides or {})
    for key, value in overrides.items():
        if key == "out" and Path(value).resolve() != root.resolve():
            raise ConfigError(f"--resume continues in {root}; drop --out {value}")
        if key in KEYS or key not in EXECUTION_KEYS:
            raise ConfigError(
                f"cannot change {key!r} when resuming a portfolio (it would change its "
                "searches or their budget)"
            )
    saved = manifest.get("config")
    if not isinstance(saved, dict):
        raise RunDirError(f"{root / MANIFEST}: not a wnchl portfolio manifest (no config)")
    overrides.pop("out", None)
    cfg = make_config({**saved, **overrides, "out": str(root)}, source=str(root / MANIFEST))
    return _run(root, manifest, cfg, overrides=overrides, progress=progress)


def _run(
    root: Path,
    manifest: dict[str, Any],
    cfg: Any,
    *,
    overrides: dict[str, Any],
    progress: str,
) -> PortfolioResult:
    from wnchl.rundir import status
    from wnchl.train import resume, train

    k = manifest["searches"]
    results = []
    for i, sub in enumerate(_search_configs(cfg, manifest)):
        where = search_dir(root, i)
        print(
            f"portfolio {root}: search {i + 1}/{k} (seed {sub.seed}, "
            f"{manifest['search_evals']} evaluations)",
            file=sys.stderr,
        )
        if status(where) != "run":  # not begun, or stopped before its first checkpoint
            res = train(sub, progress=progress)
        else:
            res = resume(where, overrides=overrides, progress=progress)
        results.append(res)
        if res.interrupted:
            return PortfolioResult(root, True, results, None, where)
    if manifest.get("race_at") is None:
        return PortfolioResult(root, False, results, pick(root, manifest, cfg, progress))
    # A race: the pick at race_at, then the picked search goes on alone.
    cut = race_cut(root, manifest, cfg, progress)
    best = cut["picked_index"]
    where = search_dir(root, best)
    print(
        f"portfolio {root}: search {best + 1}/{k} picked at {manifest['race_at']} "
        f"evaluations; on to {cut['final_evals']}",
        file=sys.stderr,
    )
    res = resume(where, overrides={**overrides, "max_evals": cut["final_evals"]}, progress=progress)
    results[best] = res
    if res.interrupted:
        return PortfolioResult(root, True, results, None, where)
    return PortfolioResult(root, False, results, _race_pick(root, manifest, cut))


def _spent(where: Path) -> int:
    from wnchl.rundir import read_log

    log = read_log(where)
    return int(log[-1]["evaluations"]) if log else 0


def _validate(root: Path, manifest: dict[str, Any], cfg: Any, progress: str) -> dict[str, Any]:
    """Every search's recommended solution on the portfolio seed's validation episodes
    (as long as training's), and what the searches spent."""
    from wnchl.policy import load_policy
    from wnchl.rundir import RECOMMENDED
    from wnchl.selection import validation_pick

    items, spent = [], 0
    for i in range(manifest["searches"]):
        where = search_dir(root, i)
        path = where / RECOMMENDED
        if not path.exists():
            raise RunDirError(f"{where}: no {RECOMMENDED}; the search is not finished")
        items.append((f"search{i}", load_policy(path)))
        spent += _spent(where)
    result = validation_pick(
        items,
        episodes=manifest["pick_episodes"],
        seed=manifest["seed"],
        workers=cfg.workers,
        max_steps=cfg.max_steps,
        progress=progress,
    )
    result["search_evaluations"] = spent
    result["total_evaluations"] = spent + result["evaluations"]
    return result


def _read_made(path: Path) -> dict[str, Any] | None:
    try:
        made = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return made if isinstance(made, dict) and "picked" in made else None


def _made_pick(root: Path) -> dict[str, Any] | None:
    """pick.json's result when the pick and its policy copy are both written (a damaged
    pick.json is None: the pick is made again, with the same result)."""
    from wnchl.rundir import RECOMMENDED

    done = root / PICK
    return _read_made(done) if done.exists() and (root / RECOMMENDED).exists() else None


def _write_pick(root: Path, result: dict[str, Any]) -> dict[str, Any]:
    """The picked search's recommended solution copied up, then pick.json."""
    from wnchl.rundir import RECOMMENDED

    best = search_dir(root, result["picked_index"])
    crash_point()  # the pick is remade until both files are there
    atomic_write(root / RECOMMENDED, (best / RECOMMENDED).read_bytes())
    crash_point()
    atomic_write(root / PICK, (json.dumps(result, indent=2) + "\n").encode())
    return result


def pick(root: Path, manifest: dict[str, Any], cfg: Any, progress: str) -> dict[str, Any]:
    """The pick among the finished searches (read back when it was made already)."""
    made = _made_pick(root)
    return made if made is not None else _write_pick(root, _validate(root, manifest, cfg, progress))


def race_cut(root: Path, manifest: dict[str, Any], cfg: Any, progress: str) -> dict[str, Any]:
    """A race's pick at ``race_at`` (read back once made: the picked search goes on from
    there, so it could not be made again) and the picked search's final budget: what the
    others and the pick left of ``max_evals``."""
    done = root / CUT
    if done.exists():
        made = _read_made(done)
        if made is None or not isinstance(made.get("final_evals"), int):
            raise RunDirError(
                f"{done}: damaged, and the picked search has gone on from it: restore the "
                "file, or start the portfolio again"
            )
        return made
    result = _validate(root, manifest, cfg, progress)
    best, k = result["picked_index"], manifest["searches"]
    others = sum(_spent(search_dir(root, i)) for i in range(k) if i != best)
    result["race_at"] = manifest["race_at"]
    result["final_evals"] = manifest["max_evals"] - result["evaluations"] - others
    crash_point()
    atomic_write(done, (json.dumps(result, indent=2) + "\n").encode())
    return result


def _race_pick(root: Path, manifest: dict[str, Any], cut: dict[str, Any]) -> dict[str, Any]:
    """A finished race's outcome: the picked search's recommended solution, what every
    search and the pick spent."""
    made = _made_pick(root)
    if made is not None:
        return made
    spent = sum(_spent(search_dir(root, i)) for i in range(manifest["searches"]))
    result = {**cut, "search_evaluations": spent, "total_evaluations": spent + cut["evaluations"]}
    return _write_pick(root, result)
