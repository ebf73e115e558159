"""Microcontroller targets: what they are, how big an export is on them, how it runs.

- :mod:`~wnchl.targets.registry`: the chips (host, Cortex-M4F, Cortex-M0+, ATmega328P,
  ATmega2560), their toolchain flags and limits, and how to build a firmware for them.
- :mod:`~wnchl.targets.size`: flash / RAM / stack from the real toolchain, fit check.
- :mod:`~wnchl.targets.emulate`: replay firmware on simavr / qemu, cost per step, stack.

Checking the replayed actions against Python is :mod:`wnchl.checks.on_target`.
All builds are cached by content hash (:mod:`wnchl.cbridge`).
"""

from wnchl.targets.emulate import TargetRun, replay_steps, run_on_target
from wnchl.targets.registry import (
    CONTROL_PERIOD,
    TARGETS,
    Target,
    TargetError,
    check_cmodel,
    check_dtype,
    get_target,
    require,
)
from wnchl.targets.size import (
    SectionSizes,
    TargetSize,
    check_fit,
    fit_hints,
    measure,
    parse_size_sysv,
)

__all__ = [
    "CONTROL_PERIOD",
    "TARGETS",
    "SectionSizes",
    "Target",
    "TargetError",
    "TargetRun",
    "TargetSize",
    "check_cmodel",
    "check_dtype",
    "check_fit",
    "fit_hints",
    "get_target",
    "measure",
    "parse_size_sysv",
    "replay_steps",
    "require",
    "run_on_target",
]
