"""Run an export on an emulated chip: the replay firmware, its output, its cost per step.

:func:`run_on_target` builds a *replay* firmware that feeds a recorded observation
sequence through the controller on the emulated chip (simavr for AVR, qemu ``mps2`` for
Cortex-M, natively for the host) and returns the actions, the cost per step (exact
cycles on simavr, retired instructions on qemu with ``-icount shift=0``) and the
measured stack high-water mark (stack painting). Judging the actions is
:mod:`wnchl.checks.on_target`'s job.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wnchl.c_runtime import read as read_runtime
from wnchl.cbridge import BuildError, build
from wnchl.codegen.generate import CModel, generate, render_firmware
from wnchl.targets.registry import (
    Target,
    TargetError,
    build_for,
    check_cmodel,
    get_target,
    require,
    runtime_files,
)
from wnchl.targets.size import measure


@dataclass
class TargetRun:
    """One replay on a target: actions, cost per step, stack high-water."""

    target: str
    steps: int
    actions: np.ndarray  # (T, n_L) in the export's precision
    nonfinite_steps: int
    # (T,) cycles (simavr, exact) or instructions (qemu: SysTick ticks x instructions per
    # tick, so a single step is known to ±1 tick = ±40 instructions; sums are exact)
    cost_per_step: np.ndarray | None
    cost_unit: str | None
    stack_used: int | None  # step's painted-stack high-water (AVR: from RAMEND; ARM: below
    # main's stack pointer)
    elf: Path

    @property
    def cost_median(self) -> float | None:
        return None if self.cost_per_step is None else float(np.median(self.cost_per_step))

    @property
    def cost_max(self) -> float | None:
        return None if self.cost_per_step is None else float(np.max(self.cost_per_step))


def simavr_program(source: str, what: str) -> Path:
    """Build (cached) a host program that drives simavr, from ``c_runtime/avr/SOURCE``."""
    try:
        return build(
            {source: read_runtime(f"avr/{source}")},
            [source],
            kind="exe",
            output=Path(source).stem,
            flags=("-O2", "-Wall"),
            libs=("-lsimavr", "-lelf"),
        )
    except BuildError as exc:
        raise TargetError(
            f"cannot build the simavr {what} (libsimavr-dev, libelf-dev): {exc}"
        ) from None


def _runner_path() -> Path:
    return simavr_program("simavr_run.c", "runner")


def _parse_run(
    text: str, cm: CModel, target: Target
) -> tuple[np.ndarray, int, list[float], int | None]:
    """Actions, count of steps with non-finite inputs, cost per interval, stack."""
    dt = np.dtype(np.float32 if cm.dtype == "float32" else np.float64)
    acts, costs, marks, stack, bad = [], [], [], None, 0
    ended = False
    per_tick = 1.0
    for line in text.splitlines():
        if line.startswith("K "):  # qemu: SysTick ticks of a known instruction count
            ticks, instr = (int(v) for v in line.split()[1:3])
            per_tick = instr / max(ticks, 1)
            per_tick = (
                float(round(per_tick)) if abs(per_tick - round(per_tick)) < 0.02 else per_tick
            )
        if line.startswith("A "):
            parts = line.split()
            acts.append(np.frombuffer(bytes.fromhex(parts[1]), dtype=dt))
            bad += "!" in parts[2:]
        elif line.startswith("D "):
            costs.append(int(line.split()[1]) * per_tick)
        elif line.startswith("T "):
            marks.append(int(line.split()[1]))
        elif line.startswith("S "):
            stack = int(line.split()[1])
        elif line.strip() == "E":
            ended = True
    if not ended:
        raise TargetError(f"{target.name}: firmware did not finish (output: {text[-300:]!r})")
    if marks:
        costs = [float(b - a) for a, b in zip(marks[0::2], marks[1::2], strict=True)]
    return np.array(acts), bad, costs, stack


def run_on_target(
    cm: CModel,
    target: Target | str,
    observations: np.ndarray,
    *,
    rec_source: str = "",
    timeout: float = 600.0,
) -> TargetRun:
    """Build the replay firmware for ``target`` and run it on its emulator (or natively)."""
    target = get_target(target) if isinstance(target, str) else target
    check_cmodel(cm, target)
    require(target)
    src = generate(cm)
    files = dict(src.files)
    files.update(runtime_files(target))
    files["firmware.c"] = render_firmware(cm, observations, rec_source)
    elf = build_for(target, files, ["firmware.c", f"{cm.name}.c"], "replay.elf", specs="rdimon")
    if target.family == "host":
        cmd = [str(elf)]
    elif target.family == "avr":
        cmd = [str(_runner_path()), target.name, str(target.clock_hz), str(int(4e10)), str(elf)]
    else:
        cmd = [
            "qemu-system-arm",
            "-M",
            str(target.emulator),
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
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise TargetError(f"{target.name}: emulator run exceeded {timeout:g} s") from None
    if res.returncode != 0:
        raise TargetError(
            f"{target.name}: run failed (exit {res.returncode}): "
            f"{(res.stderr or res.stdout).strip()[-300:]}"
        )
    acts, bad, costs, stack = _parse_run(res.stdout, cm, target)
    t = len(observations)
    if acts.shape != (t, int(cm.sizes[-1])):
        raise TargetError(f"{target.name}: expected {t} actions, got {acts.shape}")
    cost = None
    if costs and target.cost_unit:
        c = np.asarray(costs, dtype=np.float64)
        cost = c[1:] - c[0]  # the first interval is the empty one: the timing's own cost
    return TargetRun(
        target=target.name,
        steps=t,
        actions=acts,
        nonfinite_steps=bad,
        cost_per_step=cost,
        cost_unit=target.cost_unit,
        stack_used=stack,
        elf=elf,
    )


def replay_steps(cm: CModel, target: Target | str, wanted: int = 200, *, margin: int = 1024) -> int:
    """How many recorded steps the replay firmware can hold in ``target``'s flash.

    On the ATmega328P (32 kB) a big controller leaves room for only a few dozen steps of
    28 observations (112 B each); elsewhere this is ``wanted``.
    """
    target = get_target(target) if isinstance(target, str) else target
    if target.flash is None:
        return wanted
    size = measure(cm, target)
    per_step = int(cm.sizes[0]) * (4 if cm.dtype == "float32" else 8)
    room = target.flash - size.firmware_flash - margin
    return max(1, min(wanted, room // per_step))
