"""A run directory's lifecycle: the lock, what it may hold, the order of its writes, the log.

A run directory holds::

    run.lock        flock-ed for the run's lifetime; holds the holder's PID
    config.json     the resolved configuration (every default filled in)
    config.toml     the same, in TOML
    checkpoint.npz  the strategy state + bookkeeping of the last committed generation
                    (npz + JSON, :mod:`wnchl.checkpoint`; an old checkpoint.pkl is refused)
    log.jsonl       one JSON object per generation
    best.policy     the best genome so far, as a policy file
    start.policy    a warm start's policy (``--init-policy``), copied as the run began
    provenance.json who ran it on what, per session (:mod:`wnchl.provenance`)

Every write is atomic (temp file, fsync, rename) or an append, and they happen in an
order such that a process killed between any two of them leaves a directory that
``wnchl train --out D`` starts again (nothing was computed yet) or ``--resume D``
continues exactly::

    1. run.lock                       only the lock: `train --out D` starts afresh
    2. config.json, config.toml,      unstarted: `train --out D` or `--resume D` starts it
       provenance.json (a new run),
       start.policy (a warm start)
    3. checkpoint (gen 0), log.jsonl  resumable from here on
    per generation g:
    4. best.policy, if g improved it  resume rewrites it from the checkpoint
    5. log line g, appended           resume drops lines past the checkpoint, and a torn one
       (a resume's first line: after its session is added to provenance.json)
    6. at a checkpoint: fsync the log, then the checkpoint (generation g + 1)

so a checkpointed generation is never missing from the log, even after a power cut.
``WNCHL_CRASH_AT=k`` (a test hook) kills the process just before its k-th write.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from wnchl import provenance
from wnchl.checkpoint import CHECKPOINT, OLD_PICKLE
from wnchl.errors import RunDirError, WnchlError
from wnchl.fileio import atomic_write

if TYPE_CHECKING:
    from wnchl.policy import Policy

LOCK = "run.lock"
CONFIG_JSON = "config.json"
CONFIG_TOML = "config.toml"
LOG = "log.jsonl"
BEST = "best.policy"
# The strategy's recommended solution (ES1's elite, the distribution mean of ES2 / PGPE /
# OpenAI-ES / CMA-ES), as of the checkpoint; a learning-study mark adds its test scores.
RECOMMENDED = "recommended.policy"
PROVENANCE = "provenance.json"
START = "start.policy"  # a warm start's policy: the run keeps where it began
CHECKPOINTS = (CHECKPOINT, OLD_PICKLE)  # every name a checkpoint may have (one per format)
RUN_FILES = frozenset(
    (LOCK, CONFIG_JSON, CONFIG_TOML, LOG, BEST, RECOMMENDED, PROVENANCE, START, *CHECKPOINTS)
)
_UNSTARTED_FILES = frozenset((LOCK, CONFIG_JSON, CONFIG_TOML, PROVENANCE, START))
_TEMP = re.compile(r"\.(?P<name>.+)\.[^.]+\.tmp\Z")  # atomic_write's temp files

CRASH_ENV = "WNCHL_CRASH_AT"
CRASH_EXIT = 86
_writes = 0


def crash_point() -> None:
    """Test hook: with ``WNCHL_CRASH_AT=k``, exit at once (no cleanup) before write k."""
    global _writes
    at = os.environ.get(CRASH_ENV)
    if not at:
        return
    _writes += 1
    if _writes == int(at):
        os._exit(CRASH_EXIT)


# --- what a directory holds ------------------------------------------------------------

MISSING, EMPTY, UNSTARTED, RUN, FOREIGN, NOT_DIR = (
    "missing",
    "empty",
    "unstarted",
    "run",
    "foreign",
    "not a directory",
)


def _entries(path: Path) -> set[str]:
    """The directory's entries, without the temp files a killed atomic write leaves."""
    out = set()
    for name in os.listdir(path):
        m = _TEMP.match(name)
        if m and m["name"] in RUN_FILES:
            continue
        out.add(name)
    return out


def status(path: str | os.PathLike) -> str:
    """``missing``, ``empty``, ``unstarted`` (stopped before its first checkpoint), ``run``
    (has a checkpoint), ``foreign`` (holds files that are not a run's) or ``not a directory``."""
    p = Path(path)
    if not p.exists():
        return MISSING
    if not p.is_dir():
        return NOT_DIR
    names = _entries(p)
    if any(c in names for c in CHECKPOINTS):
        return RUN
    if not names or names == {LOCK}:
        return EMPTY
    if LOCK in names and names <= _UNSTARTED_FILES:
        return UNSTARTED
    return FOREIGN


def _foreign_names(path: Path) -> str:
    names = sorted(_entries(path) - {LOCK})
    shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
    return shown


# --- the lock --------------------------------------------------------------------------

_held: set[int] = set()


def _close_held_in_child() -> None:
    # A forked worker must not keep the run locked after its parent dies (flock locks
    # belong to the open file, which fork shares): close our copy, never unlock it.
    for fd in list(_held):
        with contextlib.suppress(OSError):
            os.close(fd)
    _held.clear()


os.register_at_fork(after_in_child=_close_held_in_child)


def _lock(path: Path) -> int:
    fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _holder(fd)
        os.close(fd)
        raise RunDirError(
            f"{path} is in use by another wnchl process (PID {pid}); "
            "wait for it to finish or stop it"
        ) from None
    except BaseException:
        os.close(fd)
        raise
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _held.add(fd)
    return fd


def _holder(fd: int) -> str:
    for _ in range(20):  # the holder writes its PID right after it locks
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        if text:
            return text
        time.sleep(0.01)
    return "unknown"


# --- the log ---------------------------------------------------------------------------


def parse_log(path: Path) -> tuple[list[dict[str, Any]], list[int], bool]:
    """(records, end offset of each record's line, torn tail?) of a log file.

    A last line without its newline is a write cut short by a kill: it is not returned.
    Any other line that is not the next generation's record is an error naming the line.
    """
    data = path.read_bytes()
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    records: list[dict[str, Any]] = []
    ends: list[int] = []
    end = 0
    for i, line in enumerate(lines):
        end += len(line) + 1
        try:
            rec = json.loads(line)
        except (ValueError, RecursionError):  # JSONDecodeError, bad UTF-8, huge numbers
            rec = None
        if not isinstance(rec, dict) or rec.get("gen") != i or isinstance(rec.get("gen"), bool):
            what = "not a log record" if not isinstance(rec, dict) else f"not generation {i}"
            raise RunDirError(
                f"{path}, line {i + 1}: {what}; the log is damaged (nothing was changed: "
                "restore the file from a copy)"
            )
        records.append(rec)
        ends.append(end)
    return records, ends, bool(tail)


def read_log(run_dir: str | os.PathLike) -> list[dict[str, Any]]:
    """The run's per-generation records (a torn last line, from a kill, is left out)."""
    path = Path(run_dir) / LOG
    if not path.exists():
        raise WnchlError(f"{run_dir}: no {LOG} (not a run directory?)")
    return parse_log(path)[0]


# --- the directory ---------------------------------------------------------------------


class RunDir:
    """An open, locked run directory. Use :meth:`create` (a new run) or :meth:`open`
    (resume) as a context manager; every write goes through a method here."""

    def __init__(self, path: Path, kind: str = "start") -> None:
        self.path = path
        self._fd: int | None = None
        self._log: IO[str] | None = None
        self.restarted = False  # create(): an unstarted run was found and is started again
        self._session: dict[str, Any] | None = provenance.session(kind)  # written once

    # lifecycle

    @classmethod
    def create(cls, out: str | os.PathLike) -> RunDir:
        """Lock ``out`` for a new run: missing, empty, or a run stopped before it started."""
        if str(out).strip() == "":
            raise RunDirError("--out must name a directory, got an empty string")
        path = Path(out)
        _refuse_for_new(path, status(path))
        path.mkdir(parents=True, exist_ok=True)
        run = cls(path)
        run._fd = _lock(path)
        st = status(path)  # again, now that no one else can change it
        try:
            _refuse_for_new(path, st)
        except RunDirError:
            run.close()
            raise
        run.restarted = st == UNSTARTED
        return run

    @classmethod
    def open(cls, run_dir: str | os.PathLike) -> RunDir:
        """Lock an existing run (or an unstarted one with its config) to continue it."""
        path = Path(run_dir)
        _refuse_for_resume(path, status(path))
        run = cls(path, "resume")
        run._fd = _lock(path)
        try:
            _refuse_for_resume(path, status(path))
        except RunDirError:
            run.close()
            raise
        return run

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None
        if self._fd is not None:
            _held.discard(self._fd)
            os.close(self._fd)  # releases the lock; the lock file stays
            self._fd = None

    def __enter__(self) -> RunDir:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # reads

    def has_checkpoint(self) -> bool:
        """A checkpoint of any format (reading an old pickle one gives a clear refusal)."""
        return any((self.path / name).exists() for name in CHECKPOINTS)

    def saved_config(self) -> dict[str, Any] | None:
        """config.json of the run (None when missing)."""
        p = self.path / CONFIG_JSON
        if not p.exists():
            return None
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (ValueError, OSError) as exc:
            raise RunDirError(f"{p}: unreadable config ({type(exc).__name__})") from None
        if not isinstance(data, dict):
            raise RunDirError(f"{p}: not a run config")
        return data

    # writes, in the order of the module docstring

    def write_config(self, json_text: str, toml_text: str) -> None:
        """config.json then config.toml (a file already holding the text is not rewritten);
        a new run then records its session in provenance.json (a resume does so before its
        first log line: a resume with nothing left to do rewrites nothing)."""
        for name, text in ((CONFIG_JSON, json_text), (CONFIG_TOML, toml_text)):
            p = self.path / name
            data = text.encode("utf-8")
            if p.exists() and p.read_bytes() == data:
                continue
            crash_point()
            atomic_write(p, data)
        if self._session is not None and self._session["kind"] == "start":
            self._record_session()

    def _record_session(self) -> None:
        assert self._session is not None
        p = self.path / PROVENANCE
        try:
            old = p.read_text(encoding="utf-8") if p.exists() else None
        except (OSError, UnicodeDecodeError):
            old = None
        fresh = self._session["kind"] == "start"  # an earlier attempt never started
        crash_point()
        atomic_write(p, provenance.updated(old, self._session, fresh=fresh).encode())
        self._session = None

    def write_checkpoint(self, data: bytes | Callable[[Path], object]) -> None:
        """The one checkpoint write: the log reaches the disk first. ``data`` is the file's
        bytes, or a function that writes the checkpoint file atomically at the path given."""
        if self._log is not None:
            self._check_log_file()
            self._log.flush()
            os.fsync(self._log.fileno())
        crash_point()
        if callable(data):
            data(self.path / CHECKPOINT)
        else:
            atomic_write(self.path / CHECKPOINT, data)

    def write_best(self, policy: Policy) -> None:
        crash_point()
        policy.save(self.path / BEST)

    def write_start(self, policy: Policy) -> None:
        crash_point()
        policy.save(self.path / START)

    def write_recommended(self, policy: Policy) -> None:
        crash_point()
        policy.save(self.path / RECOMMENDED)

    def drop_best(self) -> None:
        if (self.path / BEST).exists():
            crash_point()
            (self.path / BEST).unlink()

    def check_log(self, generations: int) -> int | None:
        """Where the log must be cut to hold exactly generations 0 .. ``generations`` - 1
        (None: it does; records past the checkpoint and a torn last line are cut). A log
        missing a checkpointed generation, or damaged before the cut, is an error."""
        p = self.path / LOG
        if not p.exists():
            if generations:
                raise RunDirError(f"{p} is missing but the checkpoint is at {generations}")
            return None
        records, ends, torn = parse_log(p)
        if len(records) < generations:
            raise RunDirError(
                f"{p} ends at generation {len(records) - 1} but the checkpoint is at "
                f"{generations}: the log lost records"
            )
        if len(records) > generations or torn:
            return ends[generations - 1] if generations else 0
        return None

    def start_log(self, generations: int) -> None:
        """Open the log for appending after cutting it as :meth:`check_log` says."""
        p = self.path / LOG
        cut = self.check_log(generations)
        if not p.exists():
            crash_point()
            p.touch()
        elif cut is not None:
            crash_point()
            os.truncate(p, cut)
        self._log = open(p, "a", encoding="utf-8")  # noqa: SIM115 - closed by close()

    def append_log(self, record: dict[str, Any]) -> None:
        assert self._log is not None, "start_log first"
        self._check_log_file()
        if self._session is not None:  # a resume's first generation: who resumed it
            self._record_session()
        crash_point()
        self._log.write(json.dumps(record, allow_nan=False) + "\n")
        self._log.flush()

    def _check_log_file(self) -> None:
        """Stop if log.jsonl is no longer the file the run writes (replaced or removed
        under it, say by ``git stash`` or a sync tool): its records would go to a deleted
        file. Stopping before the next checkpoint keeps the log and the checkpoint on disk
        in step. Only definite evidence counts (the open file has no name left, or the path
        is gone), not inode numbers, which some network and overlay filesystems report
        differently for a path and an open descriptor."""
        assert self._log is not None
        p = self.path / LOG
        if os.fstat(self._log.fileno()).st_nlink == 0 or not p.exists():
            raise RunDirError(
                f"{p} was replaced or removed (or its directory moved) while the run was "
                f"writing it; stopped before the next checkpoint: `wnchl train --resume "
                f"{self.path}` continues from the checkpoint on disk"
            )


def _refuse_for_new(path: Path, st: str) -> None:
    if st == RUN:
        raise RunDirError(
            f"{path} already holds a run: resume it with `wnchl train --resume {path}` "
            "or choose another --out"
        )
    if st == NOT_DIR:
        raise RunDirError(f"--out {path} exists and is not a directory")
    if st == FOREIGN:
        raise RunDirError(
            f"--out {path} is not empty and holds no run ({_foreign_names(path)}); "
            "choose a new or empty directory"
        )


def _refuse_for_resume(path: Path, st: str) -> None:
    if st == MISSING:
        raise RunDirError(f"{path}: no such run directory")
    if st == NOT_DIR:
        raise RunDirError(f"{path} is not a directory")
    if st == EMPTY or (st == UNSTARTED and not (path / CONFIG_JSON).exists()):
        why = ": it was stopped before it started" if (path / LOCK).exists() else ""
        raise RunDirError(
            f"{path} holds no run to resume (no {CHECKPOINT}){why}; "
            f"start one with `wnchl train --out {path} ...`"
        )
    if st == FOREIGN:
        raise RunDirError(f"{path}: not a run directory (no {CHECKPOINT} to resume from)")
