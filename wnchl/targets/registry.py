"""The supported targets: chips, toolchain flags, memory limits, and how to build for them.

:data:`TARGETS` names the host, Cortex-M4F, Cortex-M0+, ATmega328P and ATmega2560 with
their toolchain flags, the memory of a representative chip, and the emulator that runs
them (qemu ``mps2-an386`` / ``mps2-an385``, simavr). :func:`build_for` compiles and
links a firmware for one of them through the content-hash cache of :mod:`wnchl.cbridge`,
with the same strict warning flags as every host build.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from wnchl.c_runtime import read as read_runtime
from wnchl.cbridge import NO_FMA, STRICT, BuildError, build, find_cc
from wnchl.codegen.generate import CModel
from wnchl.errors import WnchlError
from wnchl.vocab import TARGET_NAMES

# No FMA contraction anywhere (results must not depend on the target having FMA); one
# section per function / object so --gc-sections drops what the firmware does not use.
COMMON = (*NO_FMA, "-ffunction-sections", "-fdata-sections", "-fstack-usage")


class TargetError(WnchlError):
    """A target that is unknown, whose toolchain is missing, or that the controller misses."""


@dataclass(frozen=True)
class Target:
    """One microcontroller (or the host) and how to build for and run on it.

    flash / ram: bytes of a representative chip (``board``), None on the host.
    libcall_stack: bytes allowed, in the fit check, for library callees of the step
    (soft-float and libm routines have no ``-fstack-usage`` entry); the tests check it
    against the stack painted and measured on the emulator.
    """

    name: str
    family: str  # "host", "cortex_m", "avr"
    cc: str
    size_tool: str
    cflags: tuple[str, ...]
    ldflags: tuple[str, ...]
    flash: int | None
    ram: int | None
    board: str
    clock_hz: int | None
    emulator: str | None  # "simavr" or a qemu machine name
    cost_unit: str | None  # "cycles" (exact) or "instructions"
    packages: tuple[str, ...]  # Debian / Ubuntu packages of the toolchain and emulator
    libcall_stack: int = 0
    float64_ok: bool = True
    note: str = ""

    def tools(self) -> list[str]:
        tools = [self.cc, self.size_tool]
        if self.emulator == "simavr":
            tools.append("simavr")
        elif self.emulator:
            tools.append("qemu-system-arm")
        return tools

    def missing(self) -> list[str]:
        """Tools of this target that are not on PATH (empty = ready)."""
        return [t for t in self.tools() if shutil.which(t) is None]


_ARM_LD = ("-T", "mps2.ld", "-Wl,--gc-sections")
_AVR_FLAGS = ("-Os",)

_ARM_PACKAGES = ("gcc-arm-none-eabi", "libnewlib-arm-none-eabi", "qemu-system-arm")
_AVR_PACKAGES = ("gcc-avr", "avr-libc", "simavr", "libsimavr-dev", "libelf-dev")
# The same on macOS (Homebrew): Arm's own toolchain (with newlib) is a cask; avr-gcc and
# simavr come from the osx-cross/avr tap.
BREW = {
    "cortex_m": "brew install --cask gcc-arm-embedded && brew install qemu",
    "avr": "brew tap osx-cross/avr && brew install avr-gcc simavr libelf",
}

TARGETS: dict[str, Target] = {
    "host": Target(
        name="host",
        family="host",
        cc="cc",
        size_tool="size",
        cflags=("-O2",),
        ldflags=(),
        flash=None,
        ram=None,
        board="this machine",
        clock_hz=None,
        emulator=None,
        cost_unit=None,
        packages=(),
        note="the replay harness built natively: the bit-level reference",
    ),
    "cortex-m4": Target(
        name="cortex-m4",
        family="cortex_m",
        cc="arm-none-eabi-gcc",
        size_tool="arm-none-eabi-size",
        cflags=("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-O2"),
        ldflags=_ARM_LD,
        flash=512 * 1024,
        ram=128 * 1024,
        board="STM32F411 (Cortex-M4F, 100 MHz)",
        clock_hz=100_000_000,
        emulator="mps2-an386",
        cost_unit="instructions",
        packages=_ARM_PACKAGES,
        libcall_stack=64,
        float64_ok=False,
        note="single-precision FPU: float64 would be soft-float",
    ),
    "cortex-m0plus": Target(
        name="cortex-m0plus",
        family="cortex_m",
        cc="arm-none-eabi-gcc",
        size_tool="arm-none-eabi-size",
        cflags=("-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft", "-O2"),
        ldflags=_ARM_LD,
        flash=256 * 1024,
        ram=32 * 1024,
        board="SAMD21G18 (Cortex-M0+, 48 MHz, Arduino Zero)",
        clock_hz=48_000_000,
        emulator="mps2-an385",
        cost_unit="instructions",
        packages=_ARM_PACKAGES,
        libcall_stack=96,
        note="qemu has no M0+ board: the ARMv6-M binary runs on the M3 of mps2-an385 "
        "(same instructions, so the same instruction count; M0+ cycles differ)",
    ),
    "atmega328p": Target(
        name="atmega328p",
        family="avr",
        cc="avr-gcc",
        size_tool="avr-size",
        cflags=("-mmcu=atmega328p", *_AVR_FLAGS),
        ldflags=("-Wl,--gc-sections",),
        flash=32 * 1024,
        ram=2 * 1024,
        board="ATmega328P (Arduino Uno / Nano, 16 MHz)",
        clock_hz=16_000_000,
        emulator="simavr",
        cost_unit="cycles",
        packages=_AVR_PACKAGES,
        libcall_stack=48,
        float64_ok=False,
        note="avr-gcc's double is 32-bit; Arduino's bootloader takes 0.5-2 kB of the flash",
    ),
    "atmega2560": Target(
        name="atmega2560",
        family="avr",
        cc="avr-gcc",
        size_tool="avr-size",
        cflags=("-mmcu=atmega2560", *_AVR_FLAGS),
        ldflags=("-Wl,--gc-sections",),
        flash=256 * 1024,
        ram=8 * 1024,
        board="ATmega2560 (Arduino Mega, 16 MHz)",
        clock_hz=16_000_000,
        emulator="simavr",
        cost_unit="cycles",
        packages=_AVR_PACKAGES,
        libcall_stack=48,
        float64_ok=False,
        note="avr-gcc's double is 32-bit",
    ),
}

assert tuple(TARGETS) == TARGET_NAMES  # the CLI's --target choices (wnchl.vocab)

# The control rate each task must reach (seconds per control step).
CONTROL_PERIOD = {"ant": 0.0165, "vsr": 1.0 / 60.0}


def get_target(name: str) -> Target:
    if name not in TARGETS:
        raise TargetError(f"unknown target {name!r} (known: {', '.join(TARGETS)})")
    return TARGETS[name]


def require(target: Target) -> None:
    """Raise TargetError naming the Debian packages when a tool of ``target`` is missing."""
    missing = target.missing()
    if target.family == "avr" and not missing and not _have_libsimavr():
        missing = ["libsimavr (simavr/sim_avr.h)"]
    if missing:
        raise TargetError(f"{target.name} needs {', '.join(missing)}: {install_hint(target)}")


def install_hint(target: Target) -> str:
    """How to install ``target``'s tools, on one line (Debian / Ubuntu and macOS)."""
    apt = f"apt-get install {' '.join(target.packages) or 'gcc'} (Debian / Ubuntu)"
    brew = BREW.get(target.family)
    return f"{apt}, or {brew} (macOS)" if brew else apt


def _have_libsimavr() -> bool:
    return Path("/usr/include/simavr/sim_avr.h").exists() or bool(
        shutil.which("pkg-config")
        and subprocess.run(["pkg-config", "--exists", "simavr"]).returncode == 0
    )


def check_dtype(dtype: str, target: Target) -> None:
    """Refuse a real type the target cannot run as built (float64 where double is 32-bit)."""
    if dtype == "float64" and not target.float64_ok:
        raise TargetError(
            f"float64 is not available on {target.name} ({target.note}); use --dtype float32"
        )


def check_cmodel(cm: CModel, target: Target) -> None:
    """Refuse an export the target cannot run as built (:func:`check_dtype`)."""
    check_dtype(cm.dtype, target)


def runtime_files(target: Target) -> dict[str, str]:
    """The hand-written harness files a firmware for ``target`` is built with."""
    files = {"wnchl_target.h": read_runtime(f"{target.family}/wnchl_target.h")}
    if target.family == "cortex_m":
        files["startup.c"] = read_runtime("cortex_m/startup.c")
        files["mps2.ld"] = read_runtime("cortex_m/mps2.ld")
    return files


def build_for(
    target: Target,
    files: dict[str, str],
    sources: list[str],
    output: str,
    *,
    extra: tuple[str, ...] = (),
    specs: str = "nosys",
) -> Path:
    """Compile + link for ``target``; returns the ELF (``.su`` files lie beside it)."""
    require(target)
    cc = find_cc() if target.family == "host" else target.cc
    flags = STRICT + COMMON + target.cflags + extra
    libs: tuple[str, ...] = ("-lm",)
    if target.family == "cortex_m":
        sources = [*sources, "startup.c"]
        spec = (
            ("--specs=nano.specs", "--specs=nosys.specs")
            if specs == "nosys"
            else ("--specs=rdimon.specs",)
        )
        libs = (*target.ldflags, *spec, "-lm")
    elif target.family == "avr":
        libs = (*target.ldflags, "-lm")
    try:
        return build(files, sources, kind="exe", output=output, flags=flags, libs=libs, cc=cc)
    except BuildError as exc:
        raise TargetError(f"{target.name}: {exc}") from None
