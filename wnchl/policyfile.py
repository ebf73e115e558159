"""Reading a policy file without trusting it: the container, the arrays, the metadata.

A policy file is a zip (``.npz``) with two ``.npy`` members: ``rules`` (a real 2-D
array) and ``meta`` (UTF-8 JSON as uint8 bytes). Everything is checked before it is
used: the zip is read member by member with a size cap, each ``.npy`` header must
describe exactly the bytes that follow (so a header claiming shape (1e12, 5) is refused
before anything is allocated), no object arrays (nothing read can run code), and every
metadata field must have its JSON type (``sizes`` integers, ``version`` a number and not
``true``, ...). Any failure is one :class:`~wnchl.errors.PolicyFileError` naming the file.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import ArgumentError, PolicyFileError
from wnchl.limits import MAX_SYNAPSES
from wnchl.vocab import W0_INITS

FORMAT = "wnchl-policy"
VERSION = 1

_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
MAX_META_BYTES = 16 << 20
MAX_RULES_BYTES = 5 * 8 * MAX_SYNAPSES + 4096  # the largest HL table, float64, + header
MAX_FILE_BYTES = MAX_RULES_BYTES + MAX_META_BYTES + (1 << 20)
# What a damaged zip or .npy raises (RuntimeError: an encrypted member; NotImplementedError:
# a compression method zipfile lacks; ValueError: a malformed .npy header).
_CORRUPT = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    OSError,
    ValueError,
    NotImplementedError,
    RuntimeError,
)


def as_path(path: object, what: str = "path") -> Path:
    if not isinstance(path, str | os.PathLike) or isinstance(path, bytes):
        raise ArgumentError(f"{what} must be a file name (str or os.PathLike), got {path!r}")
    return Path(path)


def read_policy_file(path: Path) -> tuple[dict[str, Any], np.ndarray]:
    """The metadata dict and the float64 rule table of a policy file, both checked."""
    if not path.exists():
        raise PolicyFileError(f"{path}: no such policy file")
    if path.is_dir():
        raise PolicyFileError(f"{path}: is a directory, not a policy file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
    except OSError as exc:
        raise PolicyFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head.startswith(_NPY_MAGIC):
        raise PolicyFileError(f"{path}: not a wnchl policy file (a bare .npy array)")
    if not head.startswith(_ZIP_MAGIC):
        raise PolicyFileError(f"{path}: not a wnchl policy file")
    if size > MAX_FILE_BYTES:
        raise PolicyFileError(f"{path}: {size} bytes, too large for a policy file")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            if "meta.npy" not in names or "rules.npy" not in names:
                raise PolicyFileError(f"{path}: not a wnchl policy file (no rules/meta entries)")
            meta_arr = _read_npy(zf, "meta.npy", MAX_META_BYTES, path)
            rules_arr = _read_npy(zf, "rules.npy", MAX_RULES_BYTES, path)
    except PolicyFileError:
        raise
    except _CORRUPT as exc:
        raise PolicyFileError(f"{path}: truncated or corrupt ({type(exc).__name__})") from None
    if meta_arr.dtype != np.uint8 or meta_arr.ndim != 1:
        raise PolicyFileError(f"{path}: corrupt (meta is {meta_arr.dtype} {meta_arr.shape})")
    if rules_arr.dtype.kind not in "fiu":
        raise PolicyFileError(f"{path}: rules must be real numbers, got dtype {rules_arr.dtype}")
    try:
        meta = json.loads(meta_arr.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise PolicyFileError(f"{path}: corrupt metadata ({type(exc).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise PolicyFileError(f"{path}: not a wnchl policy file (format {fmt!r})")
    version = meta.get("version")
    if type(version) is not int or version < 1:
        raise _inconsistent(path, f"version {version!r}")
    if version > VERSION:
        raise PolicyFileError(
            f"{path}: policy file version {version} is newer than this wnchl supports "
            f"({VERSION}); upgrade wnchl"
        )
    return meta, np.array(rules_arr, dtype=np.float64)


def _read_npy(zf: zipfile.ZipFile, name: str, cap: int, path: Path) -> np.ndarray:
    """One ``.npy`` member, refusing a header that does not describe its bytes."""
    info = zf.getinfo(name)
    if info.file_size > cap:
        raise PolicyFileError(f"{path}: {name} holds {info.file_size} bytes, more than {cap}")
    buf = zf.read(name)  # zipfile checks the size and the CRC
    f = io.BytesIO(buf)
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
    elif version == (2, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise PolicyFileError(f"{path}: {name} has an unsupported .npy version {version}")
    if dtype.hasobject:
        raise PolicyFileError(f"{path}: {name} holds Python objects (refused: they could run code)")
    need = math.prod(shape) * dtype.itemsize
    have = len(buf) - f.tell()
    if need != have:
        raise PolicyFileError(
            f"{path}: truncated or corrupt ({name} claims shape {shape}, {need} bytes, "
            f"but holds {have})"
        )
    arr = np.frombuffer(buf, dtype=dtype, count=math.prod(shape), offset=f.tell())
    return arr.reshape(shape, order="F" if fortran else "C")


def _field(meta: dict[str, Any], key: str, types: tuple[Any, ...], default: Any, path: Path) -> Any:
    if key not in meta:
        return default
    v = meta[key]
    if v is None and None in types:
        return None
    # JSON true/false are bools, and bool is an int in Python: never accept one for a number.
    if isinstance(v, bool) or not isinstance(v, tuple(t for t in types if t is not None)):
        names = "/".join("null" if t is None else t.__name__ for t in types)
        raise PolicyFileError(
            f"{path}: inconsistent policy file ({key} must be {names}, got {v!r})"
        )
    return v


def policy_kwargs(meta: dict[str, Any], path: Path) -> dict[str, Any]:
    """Keyword arguments of ``make_policy`` from checked metadata (types only; values
    are checked by ``make_policy`` itself)."""
    if "model" not in meta or "sizes" not in meta:
        raise _inconsistent(path, "no model or sizes")
    sizes = _field(meta, "sizes", (list,), None, path)
    if not sizes or not all(type(s) is int for s in sizes):
        raise PolicyFileError(
            f"{path}: inconsistent policy file (sizes must be integers, got {sizes!r})"
        )
    model = _field(meta, "model", (str,), None, path)
    w0 = _field(meta, "w0", (str,), "zeros", path)
    if model == "wnchl" and w0 in W0_INITS:  # written before wnchl refused a w0 it ignored
        w0 = "zeros"
    return dict(
        model=model,
        sizes=tuple(sizes),
        mw=_field(meta, "mw", (int, None), None, path),
        eta=_field(meta, "eta", (int, float, None), None, path),
        input_activation=_field(meta, "input_activation", (str,), "tanh", path),
        w0=w0,
        seed=_field(meta, "seed", (int,), 0, path),
        task=_field(meta, "task", (str, None), None, path),
        meta=_field(meta, "meta", (dict, None), None, path) or {},
    )


def _inconsistent(path: Path, why: str) -> PolicyFileError:
    return PolicyFileError(f"{path}: inconsistent policy file ({why})")
