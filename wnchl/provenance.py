"""Where a run came from: what ran it, on what, when (``RUN/provenance.json``).

One record per session of the run (the start, then every resume), each with the
package version, the git commit of the package's checkout (when it runs from one; with
``dirty`` when the checkout has uncommitted changes), the command line and working
directory, the start time (UTC, ISO 8601), the host, the platform and the versions of
Python, numpy, scipy, pybullet, pymunk, cffi (and gymnasium when installed), and what
decides the machine's rounding (:func:`arithmetic`).
:class:`wnchl.rundir.RunDir` writes it with the run's config, atomically.

Runs are exact per kind of machine, not across kinds: OpenBLAS picks its kernels by CPU
(an AVX-512 host runs other kernels than an AVX2 one, which sum in another order), and
numpy dispatches its vector maths (tanh, sin, ...) by CPU too. A run resumed where either
differs continues deterministically, but no longer bit for bit as it would have where it
started; :func:`arithmetic_change` says so on resume. Pinning both makes hosts agree
(docs/reproducibility.md): ``OPENBLAS_CORETYPE`` and ``NPY_DISABLE_CPU_FEATURES``, set
before Python starts.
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


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# How a single NcHL controller updates W (wnchl/models/nchl_update.py): its rounding is
# part of a run's arithmetic. "rank-8 gemm" (one BLAS product a layer) until 2026-12-24.
NCHL_UPDATE = "synapse loop"
# How WNcHL takes its skinny products (wnchl/models/wnchl.py): "2-row" until 2026-12-24,
# "rows" (one row at a time: window sums from WINDOW_ROWS_MIN_K slots, compact caches from
# 32) until 2026-12-25, then "fixed order" (compact caches up to 16 MiB: wnchl_products.py's
# loops, P̄ and the block sums included, each sum in one order whatever the CPU; window
# sums as "rows"). Two commits of that day carried the name before the step was final
# (8ce1307, 7497d6d); no WNcHL run was started on them. "fixed window" since 2026-12-25's
# session 19: the window sums too (wnchl_products.WindowLayer / RowSums, from the first
# step), the compact caches unchanged.
WNCHL_PRODUCTS = "fixed window"
# The window sums' first slot taken one row at a time under "rows" / "fixed order" (their
# WINDOW_ROWS_MIN_K); below it they kept the 2-row products.
_ROWS_FROM_K = 8


def arithmetic() -> dict[str, Any]:
    """What decides this process's floating-point results beyond the code: the CPU, the
    BLAS libraries' kernels (threadpoolctl) and numpy's enabled vector-maths targets."""
    blas: list[str] = []
    try:
        import numpy  # noqa: F401 - load the BLAS libraries the models use, to list them
        import scipy.linalg  # noqa: F401
        from threadpoolctl import threadpool_info

        for lib in threadpool_info():
            if lib.get("user_api") == "blas":
                parts = (lib.get("internal_api"), lib.get("version"), lib.get("architecture"))
                blas.append(" ".join(str(x) for x in parts if x))
    except Exception:  # noqa: BLE001 - provenance must never stop a run
        pass
    simd: list[str] = []
    try:
        import importlib

        umath = importlib.import_module("numpy._core._multiarray_umath")
        features = umath.__cpu_features__
        simd = [t for t in umath.__cpu_dispatch__ if features.get(t)]
    except Exception:  # noqa: BLE001 - an older or newer numpy keeps these elsewhere
        pass
    return {
        "cpu": _cpu_model(),
        "blas": sorted(set(blas)),
        "numpy_simd": simd,
        "nchl_update": NCHL_UPDATE,
        "wnchl_products": WNCHL_PRODUCTS,
    }


def _wnchl_rounding(products: str, form: str, mw: int) -> str:
    """How a float WNcHL training controller of this form and window rounds under the
    products version ``products`` (:data:`WNCHL_PRODUCTS` of the day)."""
    if form == "window":
        if products not in ("2-row", "rows", "fixed order"):
            return products
        return "2-row" if products == "2-row" or mw < _ROWS_FROM_K else "rows"
    if form == "compact caches":
        if products in ("2-row", "rows"):  # "rows" took them one at a time from 32 slots
            return "rows" if products == "rows" and mw >= 32 else "2-row"
        return "fixed order"  # "fixed order" and every later version
    return "slot caches"  # never changed


# Training controllers are single and float64 (what choose_form is asked below); a batched
# or float32 training controller would need its own form here. The form of a run begun
# under an older version is taken with today's caps: every older version rounds
# differently from "fixed order" wherever the compact caches run now, and every version
# before "fixed window" from it wherever the window sums run, so the answer holds.
def _wnchl_products_change_bits(
    then: str, now: str, sizes: tuple[int, ...] | None, mw: int | None
) -> bool:
    """Whether a float WNcHL training controller (single, float64) of this net and window
    rounds differently under products versions ``then`` and ``now``."""
    from wnchl.models.wnchl import choose_form
    from wnchl.nets import Net

    if sizes is None or mw is None:
        return False
    form = choose_form(Net(tuple(sizes)), mw, False, 8)
    return _wnchl_rounding(then, form, mw) != _wnchl_rounding(now, form, mw)


def arithmetic_change(
    then: Any,
    now: dict[str, Any],
    model: str | None = None,
    *,
    mw: int | None = None,
    sizes: tuple[int, ...] | None = None,
    fixed: bool = False,
) -> str | None:
    """A one-line note when ``now`` (:func:`arithmetic`) would round differently from the
    record ``then`` (a run's first session) for a run of ``model`` (net ``sizes``, window
    ``mw``; ``fixed``: integer arithmetic, which none of these change); None when they
    agree or ``then`` is unknown."""
    if not isinstance(then, dict):
        return None
    diffs = []
    for key, what in (("blas", "BLAS kernels"), ("numpy_simd", "numpy vector targets")):
        a, b = then.get(key), now.get(key, [])
        if isinstance(a, list) and a != b:
            shown = [", ".join(map(str, v)) or "none" for v in (a, list(b))]
            diffs.append(f"{what} {shown[0]} -> {shown[1]}")
    if model == "nchl" and not fixed:  # records without the key: the gemm update
        a, b = then.get("nchl_update", "rank-8 gemm"), now.get("nchl_update")
        if a != b:
            diffs.append(f"the NcHL update {a} -> {b}")
    if model == "wnchl" and not fixed:
        a, b = then.get("wnchl_products", "2-row"), str(now.get("wnchl_products"))
        if _wnchl_products_change_bits(str(a), b, sizes, mw):
            diffs.append(f"the WNcHL products {a} -> {b}")
    if not diffs:
        return None
    return (
        f"note: this run started on {then.get('cpu', 'another CPU')}; here "
        + "; ".join(diffs)
        + ": it resumes deterministically, but not bit for bit as it would have there "
        "(docs/reproducibility.md)"
    )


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
        "arithmetic": arithmetic(),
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


def first_arithmetic(run_dir: str | os.PathLike) -> Any:
    """The arithmetic record of the run's first session (None: none, or unreadable)."""
    try:
        sessions = read(run_dir)["sessions"]
        return sessions[0].get("arithmetic") if sessions else None
    except (OSError, ValueError, TypeError, KeyError, AttributeError, IndexError):
        return None
