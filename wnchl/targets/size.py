"""Flash, RAM and stack of an export on a target, from the real cross toolchain.

:func:`measure` builds a minimal firmware twice (with the controller, and a baseline with
the same I/O but no controller) and reads the toolchain's ``size -A``; the difference is
the controller's own flash (text + data) and RAM (data + bss). ``-fstack-usage`` gives the
frames of ``main`` and of the controller's functions; :func:`check_fit` refuses a
controller that does not fit with a one-line :class:`TargetError`. Sizes follow the
emlearn convention: flash = text + data, RAM = data + bss (+ stack).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from wnchl.codegen.generate import CModel, generate, layout, render_size_main
from wnchl.targets.registry import (
    TARGETS,
    Target,
    TargetError,
    build_for,
    check_cmodel,
    get_target,
    runtime_files,
)


@dataclass(frozen=True)
class SectionSizes:
    """Berkeley-style totals from ``size -A`` (per-section, parsed and classified)."""

    text: int
    data: int
    bss: int
    sections: dict[str, int] = field(default_factory=dict)

    @property
    def flash(self) -> int:
        return self.text + self.data

    @property
    def ram(self) -> int:
        return self.data + self.bss


_TEXT_SECTIONS = re.compile(
    r"^\.(text|rodata|init|fini|ARM\.exidx|ARM\.extab|vectors|"
    r"init_array|fini_array|preinit_array|eh_frame|gcc_except_table)"
)
_DATA_SECTIONS = re.compile(r"^\.(data|tdata)")
_BSS_SECTIONS = re.compile(r"^\.(bss|noinit|tbss)")


def parse_size_sysv(text: str) -> SectionSizes:
    """Classify the sections of ``size -A`` output: code/constants, data, zero-init.

    Non-allocated sections (.comment, .debug*, .ARM.attributes, AVR's .stab*) are skipped.
    """
    secs: dict[str, int] = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            secs[parts[0]] = secs.get(parts[0], 0) + int(parts[1])
    text_b = sum(v for k, v in secs.items() if _TEXT_SECTIONS.match(k))
    data_b = sum(v for k, v in secs.items() if _DATA_SECTIONS.match(k))
    bss_b = sum(v for k, v in secs.items() if _BSS_SECTIONS.match(k))
    return SectionSizes(text_b, data_b, bss_b, secs)


def elf_sizes(elf: Path, target: Target) -> SectionSizes:
    """Sizes of a linked ELF. Microcontrollers: ``size -A`` classified by section name.
    Host: a dynamically linked executable has dozens of loader sections (.got, .plt,
    .dynamic, ...), so there the Berkeley totals of ``size`` itself are used."""
    tool = target.size_tool if target.family != "host" else (shutil.which("size") or "size")
    fmt = "--format=berkeley" if target.family == "host" else "-A"
    res = subprocess.run([tool, fmt, str(elf)], capture_output=True, text=True)
    if res.returncode != 0:
        raise TargetError(f"{tool} failed on {elf.name}: {res.stderr.strip()[:200]}")
    if target.family == "host":
        text, data, bss = (int(v) for v in res.stdout.splitlines()[1].split()[:3])
        return SectionSizes(text, data, bss, {})
    return parse_size_sysv(res.stdout)


def _symbol_size(elf: Path, symbol: str, target: Target) -> int:
    """Size of one object in the ELF's symbol table (``nm -S``), e.g. the static state."""
    nm = target.size_tool[: -len("size")] + "nm"
    out = subprocess.run(
        [shutil.which(nm) or nm, "-S", str(elf)], capture_output=True, text=True
    ).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3] == symbol:
            return int(parts[1], 16)
    raise TargetError(f"symbol {symbol!r} not found in {elf.name}")


def parse_stack_usage(directory: Path) -> dict[str, int]:
    """Function -> frame bytes from the ``*.su`` files gcc's ``-fstack-usage`` wrote."""
    out: dict[str, int] = {}
    for su in sorted(directory.glob("*.su")):
        for line in su.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) >= 2 and parts[1].strip().isdigit():
                fn = parts[0].rsplit(":", 1)[-1]
                out[fn] = max(out.get(fn, 0), int(parts[1]))
    return out


@dataclass(frozen=True)
class TargetSize:
    """Flash / RAM of an export on one target (bytes).

    firmware_*: the minimal firmware with the controller; baseline_*: the same without
    it; controller_* = the difference (rule table, code, state, pulled-in float / libm
    routines). stack_step: ``NAME_step``'s own frame; stack_estimate: main + step +
    init... as the fit check counts it (+ ``libcall_stack`` for library callees).
    """

    target: str
    board: str
    flash_available: int | None
    ram_available: int | None
    firmware_flash: int
    firmware_ram: int
    baseline_flash: int
    baseline_ram: int
    controller_flash: int
    controller_ram: int
    state_bytes: int
    stack_main: int
    stack_step: int
    stack_estimate: int
    sections: dict[str, int]
    firmware_elf: str = ""

    @property
    def ram_needed(self) -> int:
        return self.firmware_ram + self.stack_estimate

    @property
    def fits(self) -> bool:
        if self.flash_available is None or self.ram_available is None:
            return True
        return self.firmware_flash <= self.flash_available and self.ram_needed <= self.ram_available

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(ram_needed=self.ram_needed, fits=self.fits)
        return d

    def to_text(self) -> str:
        fl = f" of {self.flash_available} B" if self.flash_available else ""
        ra = f" of {self.ram_available} B" if self.ram_available else ""
        return "\n".join(
            [
                f"target {self.target} ({self.board}):",
                f"  controller's own : flash {self.controller_flash} B, "
                f"RAM {self.controller_ram} B (state struct {self.state_bytes} B)",
                f"  whole firmware   : flash {self.firmware_flash} B{fl}, "
                f"RAM {self.firmware_ram} B + stack {self.stack_estimate} B "
                f"= {self.ram_needed} B{ra}",
                f"  stack            : NAME_step frame {self.stack_step} B, "
                f"main {self.stack_main} B (estimate includes library callees)",
                f"  baseline (no controller): flash {self.baseline_flash} B, "
                f"RAM {self.baseline_ram} B",
                "  fits" if self.fits else "  DOES NOT FIT",
            ]
        )


def measure(cm: CModel, target: Target | str) -> TargetSize:
    """Cross-compile the minimal firmware (with and without the controller) and measure."""
    target = get_target(target) if isinstance(target, str) else target
    check_cmodel(cm, target)
    if target.family == "avr":
        lay = layout(cm)
        state = lay.state_bytes(4, {"int8": 1, "int16": 2}.get(cm.activation_dtype), packed=True)
        if state > 0x7FFF:  # avr-gcc refuses objects over half its 16-bit address space
            raise TargetError(
                f"controller does not fit {target.name}: its state alone needs {state} B RAM, "
                f"{target.name} has {target.ram} B ({state - (target.ram or 0)} B over; "
                f"too large even to compile for AVR)"
                + ("; try --model wnchl --mw 2 (no weights stored)" if cm.model != "wnchl" else "")
            )
    src = generate(cm)
    files = dict(src.files)
    files.update(runtime_files(target))
    files["size_main.c"] = render_size_main(cm)
    # Link the size firmware with room to spare, so that an export too big for the chip
    # is still measured (and refused by check_fit with its real figures).
    room = (
        ("-Wl,--defsym=__DATA_REGION_LENGTH__=0xffa0,--defsym=__TEXT_REGION_LENGTH__=0x800000",)
        if target.family == "avr"
        else ()
    )
    fw = build_for(target, files, ["size_main.c", f"{cm.name}.c"], "size_fw.elf", extra=room)
    base = build_for(
        target, files, ["size_main.c"], "size_base.elf", extra=("-DWNCHL_BASELINE", *room)
    )
    s_fw, s_base = elf_sizes(fw, target), elf_sizes(base, target)
    su = parse_stack_usage(fw.parent)
    step = su.get(f"{cm.name}_step", 0)
    main = su.get("main", 0)
    init = su.get(f"{cm.name}_init", 0)
    # The step (or init) runs inside main; calls cost a return address each.
    ret = 3 if target.name == "atmega2560" else (2 if target.family == "avr" else 8)
    est = main + ret + max(step, init) + ret + target.libcall_stack
    return TargetSize(
        target=target.name,
        board=target.board,
        flash_available=target.flash,
        ram_available=target.ram,
        firmware_flash=s_fw.flash,
        firmware_ram=s_fw.ram,
        baseline_flash=s_base.flash,
        baseline_ram=s_base.ram,
        controller_flash=s_fw.flash - s_base.flash,
        controller_ram=s_fw.ram - s_base.ram,
        state_bytes=_symbol_size(fw, "state", target),
        stack_main=main,
        stack_step=step,
        stack_estimate=est,
        sections=s_fw.sections,
        firmware_elf=str(fw),
    )


def fit_hints(cm: CModel, ts: TargetSize) -> list[str]:
    """What would shrink an export that does not fit: smaller stored activations, integer
    arithmetic (Q7 rules on 8-bit chips), a smaller window, a chip with the room."""
    from wnchl.targets.boards import window_hints

    hints = ["--model wnchl --mw 2 (no weights stored)"] if cm.model == "nchl" else []
    hints += window_hints(cm)
    if cm.arithmetic == "float":
        hints.append("--arithmetic fixed")
    roomy = [
        t.name
        for t in TARGETS.values()
        if t.name != ts.target
        and t.ram is not None
        and t.flash is not None
        and t.ram >= ts.ram_needed
        and t.flash >= ts.firmware_flash
    ]
    if roomy:
        hints.append(f"--target {min(roomy, key=lambda n: TARGETS[n].ram or 0)}")
    return hints


def check_fit(ts: TargetSize, hints: Sequence[str] = ()) -> None:
    """Raise TargetError with a one-line reason (and ``hints``, what to try) when ``ts``
    does not fit its chip."""
    tail = f"; try {' or '.join(hints)}" if hints else ""
    if ts.flash_available is not None and ts.firmware_flash > ts.flash_available:
        raise TargetError(
            f"controller does not fit {ts.target}: needs {ts.firmware_flash} B flash "
            f"(controller {ts.controller_flash} B), {ts.target} has {ts.flash_available} B "
            f"({ts.firmware_flash - ts.flash_available} B over){tail}"
        )
    if ts.ram_available is not None and ts.ram_needed > ts.ram_available:
        raise TargetError(
            f"controller does not fit {ts.target}: needs {ts.ram_needed} B RAM "
            f"(data+bss {ts.firmware_ram} B + stack {ts.stack_estimate} B), {ts.target} has "
            f"{ts.ram_available} B ({ts.ram_needed - ts.ram_available} B over){tail}"
        )
