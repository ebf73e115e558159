"""Compile C (content-hash cache) and load an export through cffi.

- :func:`build` compiles sources given as text into a shared library, an object or an
  executable, with the host compiler or a cross compiler. Builds are cached by content
  hash (sources + flags + compiler identity) under ``$WNCHL_CACHE_DIR`` (default
  ``$XDG_CACHE_HOME/wnchl`` or ``~/.cache/wnchl``), so the same export is compiled once
  per machine. A cache entry is written to a temp directory and renamed into place, so
  concurrent builds never see half a file.
- :func:`load_library` compiles an export with its host bridge into a shared library and
  loads it with cffi's ABI mode; :class:`CController` has the Python controller's
  interface (``reset()``, ``step(obs)``, ``n_in``, ``n_out``, ``activations``), so the
  same episode runner drives a simulator with the C code.

:data:`STRICT` is the one home of the warning flags every build of generated C uses
(host, sanitizer and cross builds alike).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from functools import cache
from pathlib import Path

import cffi
import numpy as np

from wnchl.codegen.generate import CModel, CSources, generate, render_bridge
from wnchl.errors import WnchlError

# The flags the embedded-codegen projects use; every build of generated C is also a lint.
STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion", "-Wfloat-conversion")
# No FMA contraction: results then do not depend on the target having FMA.
NO_FMA = ("-ffp-contract=off",)
OPT = ("-O2", *NO_FMA)
SANITIZE = (
    "-O1",
    "-g",
    *NO_FMA,
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=all",
    "-fno-omit-frame-pointer",
)


class BuildError(WnchlError):
    """The C compiler is missing or rejected the generated code."""


def find_cc() -> str:
    """The host C compiler: ``$CC``, else ``cc`` or ``gcc`` on PATH."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise BuildError("no C compiler found (install gcc or set CC)")
    return cc


@cache
def _cc_identity(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        raise BuildError(f"C compiler {cc!r} does not run ({exc})") from None
    return out.stdout.splitlines()[0] if out.stdout else cc


def cache_dir() -> Path:
    root = os.environ.get("WNCHL_CACHE_DIR")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "wnchl"


def build(
    files: dict[str, str],
    sources: list[str],
    *,
    kind: str,
    output: str,
    flags: tuple[str, ...] = STRICT + OPT,
    libs: tuple[str, ...] = ("-lm",),
    cc: str | None = None,
) -> Path:
    """Compile ``sources`` (names in ``files``) into ``output`` and return its cached path.

    ``kind`` is ``"shared"`` (a ``.so`` for cffi), ``"exe"`` or ``"object"``; ``cc`` a
    compiler other than the host's (a cross compiler: ``arm-none-eabi-gcc``, ``avr-gcc``).
    Other files the compiler writes beside ``output`` (``*.su`` stack usage) are kept.
    """
    cc = cc or find_cc()
    extra = {"shared": ("-shared", "-fPIC"), "exe": (), "object": ("-c",)}[kind]
    h = hashlib.sha256()
    for part in (_cc_identity(cc), kind, output, *flags, *extra, *libs, *sources):
        h.update(part.encode() + b"\0")
    for fname in sorted(files):
        h.update(fname.encode() + b"\0" + files[fname].encode() + b"\0")
    key = h.hexdigest()[:24]
    root = cache_dir() / "c"
    final = root / key
    target = final / output
    if target.exists():
        return target
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{key}."))
    try:
        for fname, text in files.items():
            (tmp / fname).write_text(text, encoding="utf-8")
        cmd = [cc, *flags, *extra, *sources, "-o", output]
        if kind != "object":
            cmd += list(libs)
        res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if res.returncode != 0:
            first = (res.stderr.strip().splitlines() or ["(no output)"])[:3]
            raise BuildError(f"C compilation failed: {' | '.join(first)}")
        (tmp / "BUILD").write_text(" ".join(cmd) + "\n")
        try:
            os.replace(tmp, final)
        except OSError:  # another process finished the same build first
            if not target.exists():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return target


def object_sizes(obj: Path) -> dict[str, int]:
    """text / data / bss of a host object file, from binutils ``size`` (Berkeley format).

    Berkeley ``text`` includes read-only data (the rule table); flash = text + data and
    RAM = data + bss, the emlearn convention.
    """
    tool = shutil.which("size")
    if not tool:
        raise BuildError("binutils 'size' not found")
    out = subprocess.run(
        [tool, "--format=berkeley", str(obj)], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


class CLibrary:
    """One compiled export loaded through cffi (ABI mode: no compile step at load)."""

    def __init__(self, cm: CModel, path: Path) -> None:
        self.cmodel = cm
        self.path = path
        self.real = "float" if cm.dtype == "float32" else "double"
        self.dtype = np.dtype(np.float32 if cm.dtype == "float32" else np.float64)
        n = cm.name
        self.ffi = cffi.FFI()
        # The state is opaque here (void *): its layout is only in the generated header.
        self.ffi.cdef(
            f"size_t {n}_state_size(void);\n"
            f"void {n}_init(void *s);\n"
            f"int {n}_step(void *s, const {self.real} *obs, {self.real} *act);\n"
            f"const void *{n}_state_act(const void *s);\n"
            f"void {n}_state_load(void *s, const {self.real} *plastic, unsigned int head, "
            f"unsigned int filled);\n"
        )
        self.lib = self.ffi.dlopen(str(path))
        self.init = getattr(self.lib, f"{n}_init")
        self.step = getattr(self.lib, f"{n}_step")
        self.state_act = getattr(self.lib, f"{n}_state_act")
        self.state_load = getattr(self.lib, f"{n}_state_load")
        self.state_size = int(getattr(self.lib, f"{n}_state_size")())

    def controller(self) -> CController:
        return CController(self)


_LOADED: dict[Path, CLibrary] = {}


def load_kernel(
    files: dict[str, str],
    sources: list[str],
    output: str,
    cdef: str,
    clones: str | None,
    what: str,
    *,
    instead: str = "numpy",
    vectorise: bool = True,
) -> tuple[cffi.FFI, object] | None:
    """(ffi, lib) of a kernel that Python code (``instead``) can stand in for with the same
    bits (the NcHL update, the WNcHL products, the Ant's pybullet calls), or None when no
    compiler builds it. Tried in turn: gcc's dynamic vectoriser cost model (the default
    -O2 one leaves loops with run-time trip counts scalar; neither reorders a sum) with
    the macro ``clones`` defined (AVX2 / AVX-512 clones where the compiler makes them;
    None: no such try), the same without it, plain -O2 (only that with ``vectorise``
    False). A cache or a library that fails (an unwritable HOME) is a one-line note naming
    ``what``, never a stop: ``instead`` then runs, slower."""
    dynamic = "-fvect-cost-model=dynamic"
    tries: list[tuple[str, ...]] = []
    if vectorise:
        tries += [(dynamic, f"-D{clones}")] if clones else []
        tries.append((dynamic,))
    try:
        for extra in (*tries, ()):
            try:
                path = build(
                    files, sources, kind="shared", output=output, flags=STRICT + OPT + extra
                )
            except BuildError:
                continue
            ffi = cffi.FFI()
            ffi.cdef(cdef)
            return ffi, ffi.dlopen(str(path))
        return None
    except (OSError, cffi.FFIError) as exc:
        print(
            f"note: the {what} kernel is not available here ({exc}); using {instead} "
            "(the same results, slower)",
            file=sys.stderr,
        )
        return None


def load_library(
    cm: CModel, src: CSources | None = None, *, flags: tuple[str, ...] = STRICT + OPT
) -> CLibrary:
    """Compile (or fetch from the cache) and load the export described by ``cm``."""
    src = src or generate(cm)
    files = dict(src.files)
    files[f"{cm.name}_bridge.c"] = render_bridge(cm)
    path = build(
        files,
        [f"{cm.name}.c", f"{cm.name}_bridge.c"],
        kind="shared",
        output=f"lib{cm.name}.so",
        flags=flags,
    )
    if path not in _LOADED:
        _LOADED[path] = CLibrary(cm, path)
    return _LOADED[path]


class CController:
    """A C controller with the Python controller interface (``wnchl.tasks.runner.Controller``).

    ``step(obs)`` casts ``obs`` to the export's precision and returns the action as an
    array of that precision. ``last_nonfinite`` is the C step's return value (how many
    observation values were non-finite and used as 0); ``nonfinite_total`` sums it
    since the last ``reset``. Each instance owns its own state struct.
    """

    def __init__(self, library: CLibrary) -> None:
        self.library = library
        cm = library.cmodel
        self.sizes = tuple(cm.sizes)
        self.n_in = self.sizes[0]
        self.n_out = self.sizes[-1]
        self.dtype = library.dtype
        ffi = library.ffi
        # double[] storage: aligned for either precision and for the integer members.
        self._state = ffi.new("double[]", max(1, -(-library.state_size // 8)))
        self._obs = np.zeros(self.n_in, dtype=self.dtype)
        self._act = np.zeros(self.n_out, dtype=self.dtype)
        self._obs_c = ffi.from_buffer(f"{library.real}[]", self._obs)
        self._act_c = ffi.from_buffer(f"{library.real}[]", self._act)
        n = sum(self.sizes)
        ptr = library.state_act(self._state)
        # Stored activations: real_t, or Q7 / Q15 integers (int8 / int16 exports).
        adt = cm.activation_dtype
        store = self.dtype if adt == "float" else np.dtype(adt)
        self._act_scale = 1.0 if adt == "float" else 2.0 ** (8 * store.itemsize - 1)
        self._all = np.frombuffer(ffi.buffer(ptr, n * store.itemsize), dtype=store)
        self._bounds = np.concatenate([[0], np.cumsum(self.sizes)])
        self.preactivations: list[np.ndarray | None] | None = None
        self.reset()

    def reset(self) -> None:
        self.library.init(self._state)
        self.last_nonfinite = 0
        self.nonfinite_total = 0
        self._stepped = False

    def step(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs)
        if x.shape != (self.n_in,):
            raise WnchlError(f"observation must have shape ({self.n_in},), got {x.shape}")
        self._obs[:] = x
        self.last_nonfinite = int(self.library.step(self._state, self._obs_c, self._act_c))
        self.nonfinite_total += self.last_nonfinite
        self._stepped = True
        return self._act.copy()

    def load_state(self, plastic: np.ndarray, head: int = 0, filled: int = 0) -> None:
        """Overwrite the plastic state: the window (M_w, N) with its ring position, or the
        weights (W,) in synapse order. The verifier uses it to sync C to Python."""
        buf = np.ascontiguousarray(plastic, dtype=self.dtype).ravel()
        ptr = self.library.ffi.from_buffer(f"{self.library.real}[]", buf)
        self.library.state_load(self._state, ptr, int(head), int(filled))

    @property
    def activations(self) -> list[np.ndarray]:
        """Post-activations of every layer at the last step (layer 0 = φ(obs))."""
        if not self._stepped:
            return []
        b = self._bounds
        vals = (
            self._all
            if self._act_scale == 1.0
            else (self._all.astype(self.dtype) * self.dtype.type(1.0 / self._act_scale))
        )
        return [vals[b[l] : b[l + 1]].copy() for l in range(len(self.sizes))]
