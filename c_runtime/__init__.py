"""Hand-written C shared by every generated controller (installed as ``wnchl.c_runtime``).

``wnchl_kernel_float.h`` is the control step (every model, float / double arithmetic,
real or Q7 / Q15 stored activations), configured by the tables and macros of a
generated ``NAME.c``; ``wnchl_kernel_fixed.h`` the same in integer fixed point
(``--arithmetic fixed``); ``wnchl_math.h`` holds the helpers they call. ``wnchl export``
copies both beside the generated files so an export directory builds on its own.
``avr/``, ``cortex_m/`` and ``host/`` hold the firmware harnesses of the targets.
"""

from __future__ import annotations

from importlib import resources

RUNTIME_HEADERS = ("wnchl_math.h", "wnchl_kernel_float.h")
FIXED_HEADERS = ("wnchl_math.h", "wnchl_kernel_fixed.h")


def runtime_headers(arithmetic: str = "float") -> tuple[str, ...]:
    """The hand-written headers an export with this arithmetic includes."""
    return FIXED_HEADERS if arithmetic == "fixed" else RUNTIME_HEADERS


def read(name: str) -> str:
    """Text of one runtime file, e.g. ``read("wnchl_math.h")``."""
    return resources.files(__name__).joinpath(name).read_text(encoding="utf-8")
