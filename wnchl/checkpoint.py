"""Run checkpoints without pickle: strategy state + bookkeeping as npz + JSON.

A checkpoint is one ``.npz`` archive (written atomically, so a crash never leaves
half of one): every array of the strategy state and of the bookkeeping (best
genome) is an npz member ``state.<field>`` / ``book.<key>``; everything else
(format name, version, strategy state class, the run's config, scalar fields and
counters) is UTF-8 JSON in the member ``meta`` (uint8 bytes). Floats are written by
``repr``, so they read back bit for bit and a resumed run continues exactly.

Reading never runs code: ``np.load(allow_pickle=False)``, every member's size is
checked against the shape the metadata implies before it is read, every field is
type- and shape-checked against its state class. Pickle checkpoints of older
versions (``checkpoint.pkl``) are refused with a one-line message.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.fileio import atomic_write

CHECKPOINT = "checkpoint.npz"
OLD_PICKLE = "checkpoint.pkl"
FORMAT = "wnchl-checkpoint"
VERSION = 2  # 1 was the pickle format
_META = "meta"
_MAX_META = 4 << 20  # bytes of JSON: a config and a few dozen scalars need far less
# Bookkeeping the training loop keeps: name -> kind ("genome" = None or a (dim,) array).
BOOK_FIELDS = {
    "best_genome": "genome",
    "best_fitness": "float",
    "best_generation": "int",
    "evaluations": "int",
    "env_steps": "int",
    "wall_time": "float",
}


class CheckpointError(WnchlError):
    """A checkpoint that cannot be read (missing, foreign, damaged, too new, a pickle)."""


@dataclass(frozen=True)
class Checkpoint:
    """What a run needs to continue exactly: its config, strategy state, bookkeeping."""

    config: dict[str, Any]
    state: Any  # a wnchl.es StrategyState
    book: dict[str, Any]


def _scalar(v: Any) -> Any:
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        return float(v)
    if v is None or isinstance(v, str):
        return v
    raise TypeError(f"checkpoint: cannot store {type(v).__name__}")


def encode(config: dict[str, Any], state: Any, book: dict[str, Any]) -> bytes:
    """The checkpoint file's bytes."""
    arrays: dict[str, np.ndarray] = {}
    scalars: dict[str, Any] = {}
    for f in dataclasses.fields(state):
        v = getattr(state, f.name)
        if isinstance(v, np.ndarray):
            arrays[f"state.{f.name}"] = np.ascontiguousarray(v, dtype=np.float64)
        else:
            scalars[f.name] = _scalar(v)
    book_scalars: dict[str, Any] = {}
    for k in BOOK_FIELDS:
        v = book[k]
        if isinstance(v, np.ndarray):
            arrays[f"book.{k}"] = np.ascontiguousarray(v, dtype=np.float64)
        else:
            book_scalars[k] = _scalar(v)
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "state_class": type(state).__name__,
        "config": config,
        "state": scalars,
        "book": book_scalars,
    }
    text = json.dumps(meta, allow_nan=True, sort_keys=True)  # -inf before the first tell
    members: dict[str, Any] = {_META: np.frombuffer(text.encode(), dtype=np.uint8), **arrays}
    buf = io.BytesIO()
    np.savez(buf, **members)
    return buf.getvalue()


def write_checkpoint(
    run_dir: str | os.PathLike, *, config: dict[str, Any], state: Any, book: dict[str, Any]
) -> Path:
    """Write ``run_dir/checkpoint.npz`` atomically (temp file, fsync, rename)."""
    return atomic_write(Path(run_dir) / CHECKPOINT, encode(config, state, book))


def read_checkpoint(run_dir: str | os.PathLike) -> Checkpoint:
    """Read ``run_dir/checkpoint.npz``; a :class:`CheckpointError` for anything else."""
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT
    if not path.exists():
        if (run_dir / OLD_PICKLE).exists():
            raise CheckpointError(
                f"{run_dir / OLD_PICKLE}: a pickle checkpoint of an older wnchl; pickles can "
                "run code, so they are no longer loaded (finish the run with the version "
                "that wrote it, or start it again)"
            )
        raise CheckpointError(f"{run_dir}: no {CHECKPOINT} to resume from")
    try:
        with open(path, "rb") as fh:
            return decode(fh.read(), source=str(path))
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read ({exc.strerror})") from None


def decode(data: bytes, *, source: str = "checkpoint") -> Checkpoint:
    """Parse checkpoint bytes (see the module doc for what is checked)."""

    def bad(msg: str) -> CheckpointError:
        return CheckpointError(f"{source}: {msg}")

    if not data.startswith(b"PK"):
        raise bad("not a wnchl checkpoint (not an npz archive)")
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        sizes = {i.filename.removesuffix(".npy"): i.file_size for i in zf.infolist()}
        if sizes.get(_META, _MAX_META + 1) > _MAX_META:
            raise bad("not a wnchl checkpoint (no readable metadata)")
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            raw = npz[_META]
            if raw.dtype != np.uint8 or raw.ndim != 1:
                raise bad("not a wnchl checkpoint (bad metadata)")
            meta = json.loads(raw.tobytes().decode())
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise bad("not a wnchl checkpoint")
            version = meta.get("version")
            if not isinstance(version, int) or isinstance(version, bool):
                raise bad(f"bad checkpoint version {version!r}")
            if version > VERSION:
                raise bad(f"checkpoint version {version} is too new; upgrade wnchl")
            if version < VERSION:
                raise bad(f"checkpoint version {version} is not supported")

            def array(name: str, shape: tuple[int, ...]) -> np.ndarray:
                # Check the member's size before reading it: a forged header cannot make
                # us allocate more than the metadata's shapes allow.
                if sizes.get(name, 1 << 62) > 8 * math.prod(shape) + 4096:
                    raise bad(f"{name}: wrong size for shape {shape}")
                a = npz[name]
                if a.dtype != np.float64 or a.shape != shape:
                    raise bad(f"{name}: expected float64 {shape}, got {a.dtype} {a.shape}")
                return a

            state = _read_state(meta, sizes, array, bad)
            book = _read_book(meta, sizes, state.dim, array, bad)
            extra = set(sizes) - {_META} - {f"state.{k}" for k in _array_fields(state)}
            extra -= {f"book.{k}" for k, v in book.items() if isinstance(v, np.ndarray)}
            if extra:
                raise bad(f"unexpected members {sorted(extra)}")
    except CheckpointError:
        raise
    except (ValueError, KeyError, OSError, EOFError, zipfile.BadZipFile, MemoryError) as exc:
        raise bad(f"damaged checkpoint ({type(exc).__name__})") from None
    config = meta.get("config")
    if not isinstance(config, dict):
        raise bad("no run config in the checkpoint")
    return Checkpoint(config=config, state=state, book=book)


def _array_fields(state: Any) -> list[str]:
    return [
        f.name for f in dataclasses.fields(state) if isinstance(getattr(state, f.name), np.ndarray)
    ]


def _read_state(meta: dict, sizes: dict, array: Any, bad: Any) -> Any:
    from wnchl.es import state_classes

    classes = state_classes()
    name = meta.get("state_class")
    if name not in classes:
        raise bad(f"unknown strategy state {name!r}")
    cls = classes[name]
    scalars = meta.get("state")
    if not isinstance(scalars, dict):
        raise bad("no strategy state")
    dim = scalars.get("dim")
    if not isinstance(dim, int) or isinstance(dim, bool) or dim < 1:
        raise bad(f"bad genome size {dim!r}")
    values: dict[str, Any] = {}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(scalars) - names
    if unknown:
        raise bad(f"unknown state fields {sorted(unknown)}")
    for f in dataclasses.fields(cls):
        ann = str(f.type)
        member = f"state.{f.name}"
        if "ndarray" in ann:
            if member in sizes:
                values[f.name] = array(member, cls.array_shape(f.name, dim))
            elif "None" in ann and scalars.get(f.name, 0) is None:
                values[f.name] = None
            else:
                raise bad(f"state field {f.name!r} is missing")
            continue
        if f.name not in scalars:
            raise bad(f"state field {f.name!r} is missing")
        v = _check_scalar(f"state field {f.name!r}", scalars[f.name], ann, bad)
        # A hand-edited or damaged count or step size would resume into an IndexError or
        # a search that runs backwards.
        if f.name == "generation" and v < 0:
            raise bad(f"state field 'generation' must be >= 0, got {v}")
        if f.name == "sigma" and isinstance(v, float) and not (0.0 < v < math.inf):
            raise bad(f"state field 'sigma' must be a positive number, got {v}")
        values[f.name] = v
    return cls(**values)


def _check_scalar(what: str, v: Any, ann: str, bad: Any) -> Any:
    base = ann.replace(" | None", "").strip()
    if v is None:
        if "None" in ann:
            return None
        raise bad(f"{what} cannot be empty")
    if base == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            raise bad(f"{what} must be an integer, got {v!r}")
        return v
    if base == "float":
        if not isinstance(v, int | float) or isinstance(v, bool) or math.isnan(v):
            raise bad(f"{what} must be a number, got {v!r}")
        return float(v)
    if base == "bool":
        if not isinstance(v, bool):
            raise bad(f"{what} must be true or false, got {v!r}")
        return v
    if base == "str":
        if not isinstance(v, str):
            raise bad(f"{what} must be a string, got {v!r}")
        return v
    raise bad(f"{what}: unsupported type {ann}")


def _read_book(meta: dict, sizes: dict, dim: int, array: Any, bad: Any) -> dict[str, Any]:
    scalars = meta.get("book")
    if not isinstance(scalars, dict):
        raise bad("no bookkeeping")
    unknown = set(scalars) - set(BOOK_FIELDS)
    if unknown:
        raise bad(f"unknown bookkeeping keys {sorted(unknown)}")
    book: dict[str, Any] = {}
    for k, kind in BOOK_FIELDS.items():
        if kind == "genome":
            if f"book.{k}" in sizes:
                book[k] = array(f"book.{k}", (dim,))
            elif k in scalars and scalars[k] is None:
                book[k] = None
            else:
                raise bad(f"bookkeeping {k!r} is missing")
            continue
        if k not in scalars:
            raise bad(f"bookkeeping {k!r} is missing")
        book[k] = _check_scalar(f"bookkeeping {k!r}", scalars[k], kind, bad)
        if kind == "int" and k != "best_generation" and book[k] < 0:
            raise bad(f"bookkeeping {k!r} must be >= 0, got {book[k]}")
    return book
