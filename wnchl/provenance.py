"""Where a run came from: what ran it, on what, when (``RUN/provenance.json``).

One record per session of the run (the start, then every resume), each with the
package version, the git commit of the package's checkout (when it runs from one; with
``dirty`` when the checkout has uncommitted changes), the command line and working
directory, the start time (UTC, ISO 8601), the host, the platform and the versions of
Python, numpy, scipy, pybullet, pymunk, cffi (and gymnasium when installed).
:class:`wnchl.rundir.RunDir` writes it with the run's config, atomically.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import sys
from collections.abc import Iterator
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

_COMMAND: list[str] | None = None  # the `wnchl ...` command line, set by wnchl.cli
FORMAT = "wnchl-provenance"
VERSION = 1
PACKAGES = ("numpy", "scipy", "pybullet", "pymunk", "cffi", "gymnasium")


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _git(where: Path, *args: str) -> str:
    res = subprocess.run(
        ["git", "-C", str(where), *args],
        capture_output=True,
        text=True,
        timeout=10,
        env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},  # a read never takes the index lock
    )
    if res.returncode != 0:
        raise OSError(res.stderr.strip())
    return res.stdout.strip()


def git_commit(package_dir: Path | None = None) -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` of the checkout the package runs from, or None
    when it runs from elsewhere (an installed wheel, even inside another repository) or
    git is missing."""
    pkg = (package_dir or Path(__file__).parent).resolve()
    try:
        top = Path(_git(pkg, "rev-parse", "--show-toplevel")).resolve()
        if (top / pkg.name).resolve() != pkg:  # the package is not this checkout's own
            return None
        sha = _git(pkg, "rev-parse", "HEAD")
        dirty = bool(_git(pkg, "status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": sha, "dirty": dirty}


@contextlib.contextmanager
def command(argv: list[str]) -> Iterator[None]:
    """Record ``argv`` as the command line of runs made inside (``wnchl.cli`` wraps each
    command in it; elsewhere ``sys.argv`` is recorded)."""
    global _COMMAND
    saved, _COMMAND = _COMMAND, list(argv)
    try:
        yield
    finally:
        _COMMAND = saved


def session(kind: str, started: datetime | None = None) -> dict[str, Any]:
    """This process's record: ``kind`` is ``"start"`` or ``"resume"``."""
    import wnchl

    started = started or datetime.now(UTC)
    return {
        "kind": kind,
        "started": started.isoformat(timespec="seconds"),
        "wnchl": wnchl.__version__,
        "git": git_commit(),
        "argv": list(_COMMAND if _COMMAND is not None else sys.argv),
        "cwd": os.getcwd(),
        "host": platform.node(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
    }


def updated(old_text: str | None, record: dict[str, Any], *, fresh: bool) -> str:
    """provenance.json's text with ``record`` appended (``fresh``: a new run, earlier
    attempts that never started are dropped). A damaged file is replaced, and says so:
    provenance must never stop a run."""
    sessions: list[Any] = []
    note = None
    if old_text is not None and not fresh:
        try:
            data = json.loads(old_text)
            sessions = list(data["sessions"]) if data.get("format") == FORMAT else []
            if not sessions:
                raise ValueError
        except (ValueError, TypeError, KeyError, AttributeError):
            note = "an unreadable provenance.json was replaced: earlier sessions are lost"
    out: dict[str, Any] = {"format": FORMAT, "version": VERSION, "sessions": [*sessions, record]}
    if note:
        out["note"] = note
    return json.dumps(out, indent=2) + "\n"


def read(run_dir: str | os.PathLike) -> dict[str, Any]:
    """The run's provenance (``{"sessions": [...]}``)."""
    return json.loads((Path(run_dir) / "provenance.json").read_text(encoding="utf-8"))
