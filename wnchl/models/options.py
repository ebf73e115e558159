"""How a controller computes, as one value: precision, input function, storage, W⁰.

Every controller takes a :class:`ControllerOptions` instead of a row of keywords, so a new
option (e.g. fixed-point arithmetic) is added here once instead of in HL, NcHL, WNcHL and
``policy._build``. The value sets come from :mod:`wnchl.vocab`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from wnchl.errors import WnchlError
from wnchl.limits import check_seed
from wnchl.vocab import (
    ACTIVATION_DTYPES,
    ARITHMETICS,
    FIXED_ACTIVATION_DTYPES,
    INPUT_ACTIVATIONS,
    W0_INITS,
    choose,
)


def check_dtype(dtype: object) -> np.dtype:
    try:
        dt = np.dtype(dtype)  # type: ignore[call-overload]
    except TypeError:
        raise WnchlError(f"dtype must be float32 or float64, got {dtype!r}") from None
    if dt not in (np.float32, np.float64):
        raise WnchlError(f"dtype must be float32 or float64, got {dt}")
    return dt


def check_input_activation(name: object) -> str:
    return choose("input activation", name, INPUT_ACTIVATIONS)


def check_activation_dtype(name: object) -> str:
    return choose("activation dtype", name, ACTIVATION_DTYPES)


@dataclass(frozen=True)
class ControllerOptions:
    """Everything about a controller that is not its rules, sizes or window.

    dtype: float64 or float32, the precision of every array and operation.
    input_activation: φ applied to observations, "tanh" or "identity".
    activation_dtype: storage of activations, "float" or Q15 / Q7 fixed point
        ("int16" / "int8"), as the microcontroller exports with those options.
    arithmetic: "float", or "fixed": integer arithmetic throughout (activations Q7 / Q15,
        so ``activation_dtype`` must then be "int8" or "int16"; ``dtype`` is ignored, the
        interface is float32 observations and actions; :mod:`wnchl.fixedpoint`).
    w0: initial weights of HL / NcHL, "zeros" or "uniform" (U(-0.1, 0.1) from ``seed``).
    seed: seed of the W⁰ draw.
    """

    dtype: np.dtype = np.dtype(np.float64)
    input_activation: str = "tanh"
    activation_dtype: str = "float"
    arithmetic: str = "float"
    w0: str = "zeros"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "dtype", check_dtype(self.dtype))
        check_input_activation(self.input_activation)
        check_activation_dtype(self.activation_dtype)
        choose("arithmetic", self.arithmetic, ARITHMETICS)
        if self.arithmetic == "fixed" and self.activation_dtype not in FIXED_ACTIVATION_DTYPES:
            raise WnchlError(
                "fixed arithmetic stores activations as int8 or int16 (Q7 / Q15), "
                f"not {self.activation_dtype!r}: pass activation_dtype='int8' or 'int16'"
            )
        choose("w0", self.w0, W0_INITS)
        object.__setattr__(self, "seed", check_seed(self.seed))

    def replace(self, **changes: object) -> ControllerOptions:
        """A copy with some fields changed (validated like a new value)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


DEFAULT_OPTIONS = ControllerOptions()
