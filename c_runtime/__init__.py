"""Hand-written C shared by every generated controller (installed as ``wnchl.c_runtime``).

``wnchl_math.h`` holds the few helpers a generated ``NAME.c`` needs; ``wnchl export``
copies it beside the generated files so an export directory builds on its own.
"""

from __future__ import annotations

from importlib import resources

RUNTIME_HEADERS = ("wnchl_math.h",)


def read(name: str) -> str:
    """Text of one runtime file, e.g. ``read("wnchl_math.h")``."""
    return resources.files(__name__).joinpath(name).read_text(encoding="utf-8")
