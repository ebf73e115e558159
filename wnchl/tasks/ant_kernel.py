"""The Ant's per-step pybullet calls in one C call (``ant_kernel.c``), with the same bits.

Through pybullet's Python API, ``AntEnv.step`` makes seven calls (~21 µs a step against
~175 µs of physics on the AVX-512 host), four of them the same actual-state request and
one building 120 tuples. The kernel makes the
same commands through pybullet's C API: one torque command, the step, one actual-state
request and one contact request, and hands back the raw values; the env's arithmetic
on them is unchanged, so observations and rewards keep their bits (tests/test_ant_kernel.py
steps both paths side by side).

pybullet's Python module keeps its clients' C handles in a static array
(``sPhysicsClients1`` in pybullet.c) that it does not export. Its address comes from the
library's symbol table (PyPI's wheels keep it): the load address from an exported
function (``dlsym`` against the same file's ``.symtab`` entry) plus the array's offset.
The table is checked before it is trusted (pybullet's API version, whose number
changes with the struct layouts the kernel copies; an object of 1024 pointers; the client's
entry non-null and accepting commands, and a state read equal to Python's); if any check
fails, or there is no C compiler, or ``WNCHL_ANT_KERNEL=0``, the env uses the Python
calls, which give the same values.
"""

from __future__ import annotations

import os
import struct
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import WnchlError

HEADER = Path(__file__).with_name("ant_kernel.h")  # also the cffi cdef
SOURCE = Path(__file__).with_name("ant_kernel.c")

# The C API functions ant_bind takes, in its order (pybullet's PhysicsClientC_API.h).
_API = (
    "b3CanSubmitCommand",
    "b3SubmitClientCommandAndWaitStatus",
    "b3GetStatusType",
    "b3InitStepSimulationCommand",
    "b3JointControlCommandInit2",
    "b3JointControlSetDesiredForceTorque",
    "b3RequestActualStateCommandInit",
    "b3GetStatusActualState",
    "b3GetJointState",
    "b3GetLinkState",
    "b3InitRequestContactPointInformation",
    "b3SetContactFilterBodyA",
    "b3SetContactFilterBodyB",
    "b3GetContactPointInformation",
)
# The struct layouts ant_kernel.c copies are those of this SHARED_MEMORY_MAGIC_NUMBER
# (SharedMemoryPublic.h: bumped whenever they change), which getAPIVersion() returns.
API_VERSION = 202010061
_CLIENTS = "sPhysicsClients1"
_MAX_CLIENTS = 1024  # MAX_PHYSICS_CLIENTS in pybullet.c


def elf_symbols(path: str, names: set[str]) -> dict[str, tuple[int, int, int]]:
    """``{name: (value, size, type)}`` of ``names`` in a 64-bit little-endian ELF's ``.symtab``."""
    with open(path, "rb") as f:
        ident = f.read(16)
        if ident[:4] != b"\x7fELF" or ident[4] != 2 or ident[5] != 1:
            return {}
        f.seek(0x28)
        (shoff,) = struct.unpack("<Q", f.read(8))
        f.seek(0x3A)
        shentsize, shnum, _ = struct.unpack("<HHH", f.read(6))
        f.seek(shoff)
        raw = f.read(shentsize * shnum)
        sections = [struct.unpack_from("<IIQQQQIIQQ", raw, i * shentsize) for i in range(shnum)]
        out: dict[str, tuple[int, int, int]] = {}
        for sec in sections:
            if sec[1] != 2:  # SHT_SYMTAB
                continue
            strtab = sections[sec[6]]
            f.seek(strtab[4])
            strings = f.read(strtab[5])
            f.seek(sec[4])
            syms = f.read(sec[5])
            for off in range(0, len(syms), 24):
                st_name, st_info, _, _, st_value, st_size = struct.unpack_from("<IBBHQQ", syms, off)
                end = strings.find(b"\0", st_name)
                name = strings[st_name:end].decode("ascii", "replace")
                if name in names:
                    out[name] = (st_value, st_size, st_info & 0xF)
        return out


@cache
def _load() -> tuple[Any, Any, int] | None:
    """(ffi, kernel, client table address) or None where any piece is missing."""
    import pybullet

    from wnchl import cbridge

    if pybullet.getAPIVersion() != API_VERSION:
        return None
    header = HEADER.read_text(encoding="utf-8")
    loaded = cbridge.load_kernel(
        {"ant_kernel.c": SOURCE.read_text(encoding="utf-8"), "ant_kernel.h": header},
        ["ant_kernel.c"],
        "libant_kernel.so",
        header + "".join(f"void {n}(void);" for n in _API),  # pybullet's: addresses only
        None,
        "Ant step",
        instead="pybullet's Python calls",
    )
    if loaded is None:
        return None
    ffi, kernel = loaded
    so = pybullet.__file__
    try:
        syms = elf_symbols(so, {*_API, _CLIENTS})
    except OSError:
        return None
    table = syms.get(_CLIENTS)
    if table is None or table[1] != 8 * _MAX_CLIENTS or table[2] != 1:  # STT_OBJECT
        return None
    if not all(n in syms for n in _API):
        return None
    lib = ffi.dlopen(so)  # pybullet is loaded already: the same mapping
    addrs = [int(ffi.cast("uintptr_t", getattr(lib, n))) for n in _API]
    bases = {a - syms[n][0] for a, n in zip(addrs, _API, strict=True)}
    if len(bases) != 1:
        return None  # the file on disk is not the one mapped, or the table lies
    if kernel.ant_bind([ffi.cast("void *", a) for a in addrs]) != 0:  # type: ignore[attr-defined]
        return None
    return ffi, kernel, bases.pop() + table[0]


def load() -> tuple[Any, Any, int] | None:
    """(ffi, kernel, address of pybullet's client table), or None: use the Python calls."""
    if os.environ.get("WNCHL_ANT_KERNEL", "1") == "0":
        return None
    return _load()


class StepKernel:
    """One AntEnv's world driven through the kernel: its C client handle and buffers."""

    def __init__(self, ffi: Any, kernel: Any, client: Any, env: Any) -> None:
        import pybullet as pb

        from wnchl.tasks.ant import _FEET, _REV

        self._ffi, self._kernel, self._client = ffi, kernel, client
        self._robot, self._floor = env.robot, env.floor
        cid = env.client
        self._uidx = ffi.new(
            "int[8]", [pb.getJointInfo(env.robot, j, physicsClientId=cid)[4] for j in _REV]
        )
        self._rev = ffi.new("int[8]", list(_REV))
        self._feet_links = ffi.new("int[4]", list(_FEET))
        self._forces = ffi.new("double[8]")
        self._out = ffi.new("double[66]")
        self._feet = ffi.new("int[4]")
        # numpy views: .tolist() is ~2x cheaper than ffi.unpack, and the same floats
        self._out_np = np.frombuffer(ffi.buffer(self._out), dtype=np.float64)
        self._feet_np = np.frombuffer(ffi.buffer(self._feet), dtype=np.intc)

    @classmethod
    def bind(cls, env: Any) -> StepKernel | None:
        """The kernel on ``env``'s world, or None where it cannot be trusted."""
        loaded = load()
        if loaded is None:
            return None
        ffi, kernel, table = loaded
        if not 0 <= env.client < _MAX_CLIENTS:
            return None
        client = ffi.cast("void **", table)[env.client]
        if client == ffi.NULL or not kernel.ant_can_submit(client):
            return None
        self = cls(ffi, kernel, client, env)
        if self.observe() != env._read_state():  # a wrong handle would read another world
            return None
        return self

    def observe(self) -> list[float]:
        """The raw state (ant_kernel.h's ANT_NOUT values), as ``AntEnv._read_state``."""
        rc = self._kernel.ant_observe(self._client, self._robot, self._rev, self._out)
        if rc < 0:
            raise WnchlError(f"ant: pybullet's state request failed (ant_kernel code {rc})")
        return self._out_np.tolist()

    def step(self, forces: list[float]) -> tuple[list[float], list[int]]:
        """Torques, one physics step, then the raw state and the 4 feet's floor contacts."""
        self._forces[0:8] = forces
        rc = self._kernel.ant_step(
            self._client,
            self._robot,
            self._floor,
            self._uidx,
            self._forces,
            self._rev,
            self._out,
            self._feet,
            self._feet_links,
        )
        if rc < 0:
            raise WnchlError(f"ant: a pybullet command failed (ant_kernel code {rc})")
        return self._out_np.tolist(), self._feet_np.tolist()
