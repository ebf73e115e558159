"""The one home of every word a user or a file can name: models, dtypes, activations.

Everything else (CLI choices, config validation, codegen, file checks) imports these
tuples and :func:`choose`, so a value set is written once and errors read the same.
"""

from __future__ import annotations

from wnchl.errors import WnchlError

MODELS = ("hl", "nchl", "wnchl")
DTYPES = ("float32", "float64")
INPUT_ACTIVATIONS = ("tanh", "identity")
# Stored-activation formats (window + this step's values): real, Q15 or Q7 fixed point.
ACTIVATION_DTYPES = ("float", "int16", "int8")
# Initial weights of HL / NcHL: zeros, or U(-0.1, 0.1) drawn from the policy's seed.
W0_INITS = ("zeros", "uniform")
# ES1's recommended solution (wnchl train --recommend): its elite or its mean of the n best.
ES1_RECOMMEND = ("elite", "mean")
# How a controller's arithmetic is done: IEEE floating point, or integer fixed point
# (Q7 / Q15 activations, integer rules and sums: docs/export.md, "Fixed-point arithmetic").
ARITHMETICS = ("float", "fixed")
# Stored-activation formats that fixed-point arithmetic can use (the first is its default).
FIXED_ACTIVATION_DTYPES = ("int8", "int16")
# --progress of every long command (wnchl.progress): a bar on a terminal by default.
PROGRESS = ("auto", "bar", "lines", "off")
# --target of export / verify (wnchl.targets.registry holds what each one is).
TARGET_NAMES = ("host", "cortex-m4", "cortex-m0plus", "atmega328p", "atmega2560")
# --arduino BOARD (wnchl.targets.boards: which chip each one has).
ARDUINO_BOARDS = ("uno", "nano", "mega", "zero")


def choose(what: str, value: object, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else a one-line :class:`WnchlError`."""
    if not isinstance(value, str) or value not in allowed:
        raise WnchlError(f"unknown {what} {value!r} (expected one of {', '.join(allowed)})")
    return value
