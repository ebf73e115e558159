"""An emulated chip as a controller: the firmware runs inside the Python simulator loop.

:class:`LiveController` builds the *live* firmware of an export (``live.c.j2``) for a
target and starts it on its emulator (simavr through ``c_runtime/avr/simavr_live.c``,
qemu ``mps2`` with semihosting, or natively for the host). Each ``step(obs)`` sends the
observation over the emulator's byte channel and reads the actions the firmware computed
on the emulated chip, with the step's cost (exact cycles on simavr, SysTick ticks
converted to instructions on qemu). It has the Python controller's interface, so the
episode runner drives pybullet / pymunk with the emulated chip in the loop; nothing is
recorded and replayed.
"""

from __future__ import annotations

import struct
import subprocess
from pathlib import Path

import numpy as np

from wnchl.codegen.generate import CModel, generate, render_live
from wnchl.targets.emulate import simavr_program
from wnchl.targets.registry import (
    Target,
    TargetError,
    build_for,
    check_cmodel,
    get_target,
    require,
    runtime_files,
)

_CALIBRATION_INSTRUCTIONS = 200_000


def _live_runner() -> Path:
    return simavr_program("simavr_live.c", "live runner")


def live_firmware(cm: CModel, target: Target) -> Path:
    """Build (cached) the live firmware of ``cm`` for ``target``."""
    check_cmodel(cm, target)
    require(target)
    files = dict(generate(cm).files)
    files.update(runtime_files(target))
    files["live.c"] = render_live(cm)
    return build_for(target, files, ["live.c", f"{cm.name}.c"], "live.elf", specs="rdimon")


class LiveController:
    """The export ``cm`` running on ``target``'s emulator, one step per call.

    ``costs`` collects the cost of every step since the last ``reset`` (in
    ``cost_unit``: cycles on AVR, instructions on Cortex-M, None on the host);
    ``last_nonfinite`` / ``nonfinite_total`` count non-finite observations as the C step
    returns them. Close it (or use it as a context manager) to stop the emulator.
    """

    def __init__(self, cm: CModel, target: Target | str, *, timeout: float = 120.0) -> None:
        self.target = get_target(target) if isinstance(target, str) else target
        self.cm = cm
        self.n_in, self.n_out = int(cm.sizes[0]), int(cm.sizes[-1])
        self.dtype = np.dtype(np.float32 if cm.dtype == "float32" else np.float64)
        self.cost_unit = self.target.cost_unit
        elf = live_firmware(cm, self.target)
        t = self.target
        if t.family == "host":
            cmd = [str(elf)]
        elif t.family == "avr":
            cmd = [str(_live_runner()), t.name, str(t.clock_hz), str(elf)]
        else:
            cmd = [
                "qemu-system-arm",
                "-M",
                str(t.emulator),
                "-nographic",
                "-monitor",
                "none",
                "-serial",
                "null",
                "-semihosting-config",
                "enable=on,target=native",
                "-icount",
                "shift=0",
                "-kernel",
                str(elf),
            ]
        self._proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        self._timeout = timeout
        head = self._read(5)
        if head[:1] != b"W":
            self.close()
            raise TargetError(f"{t.name}: the live firmware did not start (got {head!r})")
        ticks = struct.unpack("<I", head[1:])[0]
        per_tick = _CALIBRATION_INSTRUCTIONS / max(ticks, 1)
        self._per_tick = (
            float(round(per_tick)) if abs(per_tick - round(per_tick)) < 0.02 else per_tick
        )
        self._frame = struct.Struct(f"<I{self.n_out}{'f' if self.dtype == np.float32 else 'd'}B")
        self.costs: list[float] = []
        self.last_nonfinite = 0
        self.nonfinite_total = 0

    def _read(self, n: int) -> bytes:
        assert self._proc.stdout is not None
        out = self._proc.stdout.read(n)
        if out is None or len(out) != n:
            err = self._proc.stderr.read().decode(errors="replace") if self._proc.stderr else ""
            raise TargetError(
                f"{self.target.name}: the live firmware stopped answering "
                f"({len(out or b'')} of {n} bytes; {err.strip()[-200:]})"
            )
        return out

    def _send(self, data: bytes) -> None:
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(data)
            self._proc.stdin.flush()
        except BrokenPipeError:
            raise TargetError(f"{self.target.name}: the emulator exited") from None

    def reset(self) -> None:
        self._send(b"R")
        if self._read(1) != b"r":
            raise TargetError(f"{self.target.name}: the live firmware did not reset")
        self.costs = []
        self.last_nonfinite = 0
        self.nonfinite_total = 0

    def step(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs)
        if x.shape != (self.n_in,):
            raise TargetError(f"observation must have shape ({self.n_in},), got {x.shape}")
        with np.errstate(over="ignore"):
            payload = np.ascontiguousarray(x, dtype=self.dtype.newbyteorder("<")).tobytes()
        self._send(b"S" + payload)
        vals = self._frame.unpack(self._read(self._frame.size))
        if self.cost_unit is not None:
            self.costs.append(vals[0] * self._per_tick)
        self.last_nonfinite = int(vals[-1])
        self.nonfinite_total += self.last_nonfinite
        return np.array(vals[1:-1], dtype=self.dtype)

    def close(self) -> None:
        if self._proc.poll() is None:
            try:
                assert self._proc.stdin is not None
                self._proc.stdin.write(b"Q")
                self._proc.stdin.close()
            except (BrokenPipeError, OSError):
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for f in (self._proc.stdout, self._proc.stderr):
            if f is not None:
                f.close()

    def __enter__(self) -> LiveController:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
