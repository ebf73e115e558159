"""The policy zoo: trained policies shipped with the package, named ``zoo:NAME``.

``index.json`` (here) lists the entries: ``name``, ``file`` (a policy file in this
directory), ``task``, ``model``, ``mw``, ``strategy``, ``evaluations`` (spent to find
it), ``test_mean`` / ``test_std`` (held-out test score) and ``test_episodes``.
:func:`resolve` turns ``zoo:NAME`` into the entry's file wherever a policy path is
accepted (``wnchl eval / export / verify / render``); ``wnchl zoo`` lists the entries
and ``wnchl zoo add`` adds one from a learning-study or training run (a warm-started
one's entry says where it began: ``start``).
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from wnchl.errors import WnchlError

PREFIX = "zoo:"
INDEX = "index.json"
KEYS = ("name", "task", "model", "mw", "strategy", "evaluations", "test_mean", "test_std")
ZOO_DIR = Path(__file__).parent  # tests point this at a temporary zoo
_NAME = re.compile(r"[a-z0-9][a-z0-9.-]*")


def zoo_dir() -> Path:
    return Path(ZOO_DIR)


def entries(directory: Path | None = None) -> list[dict[str, Any]]:
    """The zoo's entries, in index order (each checked for its keys and types)."""
    path = (directory or zoo_dir()) / INDEX
    if not path.exists():
        return []
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise WnchlError(f"{path}: unreadable zoo index ({exc})") from None
    if not isinstance(data, list):
        raise WnchlError(f"{path}: a zoo index is a list of entries")
    for e in data:
        _check_entry(e, path)
    return data


def _check_entry(e: Any, path: Path) -> None:
    if not isinstance(e, dict) or not isinstance(e.get("name"), str):
        raise WnchlError(f"{path}: an entry without a name")
    missing = [k for k in (*KEYS, "file") if k not in e]
    if missing:
        raise WnchlError(f"{path}: entry {e['name']!r} lacks {', '.join(missing)}")
    file = e["file"]
    if not isinstance(file, str) or Path(file).name != file or not file.endswith(".policy"):
        raise WnchlError(f"{path}: entry {e['name']!r}: file must be a .policy in the zoo")


def names() -> list[str]:
    return [e["name"] for e in entries()]


def entry(name: str) -> dict[str, Any]:
    for e in entries():
        if e["name"] == name:
            return e
    known = ", ".join(names()) or "the zoo is empty"
    raise WnchlError(f"no zoo policy {name!r} ({known}; `wnchl zoo` lists them)")


def path_of(name: str) -> Path:
    return zoo_dir() / entry(name)["file"]


def resolve(spec: str) -> str:
    """``zoo:NAME`` -> the path of that zoo policy; any other argument unchanged."""
    if isinstance(spec, str) and spec.startswith(PREFIX):
        return str(path_of(spec[len(PREFIX) :]))
    return spec


def policy_file(spec: str, *, note: bool = True) -> Path:
    """A POLICY argument's file: a policy file, a run directory's best.policy (a
    portfolio's picked recommended.policy), or zoo:NAME.
    ``note``: say so on stderr when the directory's held-out tests picked another file."""
    from wnchl.heldout import BEST_TESTED

    path = Path(resolve(spec))
    if path.is_dir():
        from wnchl.portfolio import is_portfolio
        from wnchl.rundir import RECOMMENDED

        if is_portfolio(path):  # its pick
            if (path / RECOMMENDED).exists():
                return path / RECOMMENDED
            raise WnchlError(
                f"{path}: a portfolio that has not picked its solution yet; "
                f"finish it with: wnchl train --resume {path}"
            )
        if (path / "best.policy").exists():
            if note and (path / BEST_TESTED).exists():  # the pick a user likely wants
                print(
                    f"note: {path} takes its best.policy (the best training episode); "
                    f"the held-out tests picked {path / BEST_TESTED}",
                    file=sys.stderr,
                )
            return path / "best.policy"
        raise WnchlError(
            f"{path}: a directory without best.policy (not a run directory, or a run that "
            "has not finished a generation); give a .policy file"
        )
    return path


def public(e: dict[str, Any]) -> dict[str, Any]:
    """An entry as ``wnchl zoo --json`` shows it: exactly :data:`KEYS`."""
    return {k: e[k] for k in KEYS}


def check_add(name: str, directory: Path | None = None, *, replace: bool = False) -> Path:
    """The zoo directory ``add`` would write ``name`` into, checked before any scoring:
    a valid name, a directory that is one (or can be made), and no entry of that name
    unless ``replace`` (a shipped policy is not overwritten by accident)."""
    from wnchl.outputs import check_output_dir

    if not _NAME.fullmatch(name):
        raise WnchlError(f"zoo name {name!r}: lowercase letters, digits, '.' and '-' only")
    directory = directory or zoo_dir()
    check_output_dir(directory, "--dir", [INDEX])
    if not replace and (
        any(x["name"] == name for x in entries(directory))
        or (directory / f"{name}.policy").exists()
    ):
        raise WnchlError(
            f"zoo:{name} exists in {directory}; pass --replace to replace it, or choose "
            "another name"
        )
    return directory


def add(
    name: str,
    policy_path: Path,
    *,
    strategy: str,
    evaluations: int,
    test_mean: float,
    test_std: float,
    test_episodes: int,
    start: str | None = None,
    directory: Path | None = None,
) -> dict[str, Any]:
    """Copy a policy into the zoo under ``name`` and index it (replacing an entry of
    the same name). Task, model and M_w are read from the policy file itself; ``start``
    names the policy a warm-started run began from (kept in the index, not in --json)."""
    import wnchl

    if not all(math.isfinite(v) for v in (test_mean, test_std)):
        raise WnchlError("zoo: the test score must be finite")
    directory = check_add(name, directory, replace=True)
    directory.mkdir(parents=True, exist_ok=True)
    policy = wnchl.load_policy(policy_path)
    if not policy.task:
        raise WnchlError(f"{policy_path} does not record its task")
    file = f"{name}.policy"
    policy.save(directory / file)
    e = {
        "name": name,
        "task": policy.task,
        "model": policy.model,
        "mw": policy.mw,
        "strategy": strategy,
        "evaluations": int(evaluations),
        "test_mean": float(test_mean),
        "test_std": float(test_std),
        "test_episodes": int(test_episodes),
        "file": file,
    }
    if start:
        e["start"] = str(start)
    old = entries(directory)
    if any(x["name"] == name for x in old):  # a replaced entry keeps its place
        index = [e if x["name"] == name else x for x in old]
    else:
        index = [*old, e]
    from wnchl.fileio import atomic_write

    atomic_write(directory / INDEX, (json.dumps(index, indent=2) + "\n").encode())
    return e
