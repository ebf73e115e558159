"""Where a command may write: never over a policy, a checkpoint, a log or a run's files.

Every command that writes a file the user names (``--json``, ``--out``) checks it here
first, so ``wnchl eval RUN --json RUN/best.policy`` is refused instead of destroying
the policy. Symlinks are followed: a link to a policy is the policy.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Iterable
from pathlib import Path

from wnchl.errors import WnchlError
from wnchl.fileio import atomic_write
from wnchl.rundir import CHECKPOINTS, LOCK, LOG, RUN_FILES


class OutputError(WnchlError):
    """An output path that cannot or must not be written."""


def _is_policy_file(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
    except (OSError, zipfile.BadZipFile, ValueError, RuntimeError, NotImplementedError):
        return False
    return {"meta.npy", "rules.npy"} <= names


def _in_run_dir(directory: Path) -> bool:
    return (directory / LOCK).exists() or any((directory / c).exists() for c in CHECKPOINTS)


def protected(path: Path) -> str | None:
    """What writing ``path`` would destroy (None: nothing wnchl must keep)."""
    p = path.resolve()
    if p.exists() and p.is_file():
        if p.suffix == ".policy" or _is_policy_file(p):
            return "a policy file"
        if p.name in CHECKPOINTS or p.name.startswith("checkpoint."):
            return "a checkpoint"
        if p.name == LOG:
            return "a run log"
    if _in_run_dir(p.parent) and (p.name in RUN_FILES or p.name.startswith("checkpoint.")):
        return f"the run's {p.name}"
    return None


def check_output_file(path: str | os.PathLike, flag: str) -> Path:
    """``path`` if a command may write it; otherwise a one-line OutputError naming ``flag``."""
    if str(path).strip() == "":
        raise OutputError(f"{flag} needs a file name, got an empty string")
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{flag} {p} is a directory; give a file name")
    if not p.resolve().parent.is_dir():
        raise OutputError(f"{flag}: directory {str(p.parent)!r} does not exist")
    what = protected(p)
    if what is not None:
        raise OutputError(f"{flag} {p} would overwrite {what}; choose another file")
    _probe(p.resolve().parent, f"{flag} {p}")
    return p


def _probe(directory: Path, what: str) -> None:
    """Create and remove a file in ``directory`` now, so an unwritable place (read-only,
    /proc, no permission) is an error before the work, not after it."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".wnchl-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"{what}: cannot write in {directory} ({exc.strerror})") from None


def check_output_dir(directory: str | os.PathLike, flag: str, names: Iterable[str]) -> Path:
    """``directory`` if a command may create ``names`` in it (the directory may be missing)."""
    if str(directory).strip() == "":
        raise OutputError(f"{flag} needs a directory, got an empty string")
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise OutputError(f"{flag} {d} exists and is not a directory")
    for name in names:
        what = protected(d / name)
        if what is not None:
            raise OutputError(f"{flag} {d}: writing {name} would overwrite {what}")
    existing = d.resolve()
    while not existing.exists():  # the directory is made later: its nearest ancestor
        existing = existing.parent
    if not existing.is_dir():  # mkdir would fail there, after the work
        raise OutputError(f"{flag} {d}: {existing} is not a directory")
    _probe(existing, f"{flag} {d}")
    return d


def write_output(path: Path, text: str) -> None:
    """Write a checked output atomically (a kill never leaves half a report)."""
    atomic_write(path, text.encode("utf-8"))
