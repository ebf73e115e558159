"""C code generation for plastic controllers (installed as ``wnchl.codegen``): text only.

:func:`generate` turns a :class:`CModel` (plain data: sizes, rule table, options) into
the text of ``NAME.h`` and ``NAME.c``; ``render_*`` give the host bridge, the test
driver, the target firmwares, the CMake / Zephyr project and the Arduino library.
Templates live in ``templates/``, the hand-written C they call in ``wnchl.c_runtime``.
Nothing here compiles or knows of policies: :mod:`wnchl.export` builds the CModel,
:mod:`wnchl.cbridge` and :mod:`wnchl.targets` compile the text.
"""

from wnchl.codegen.generate import (
    CModel,
    CSources,
    Layout,
    generate,
    layout,
    render_arduino,
    render_bridge,
    render_cmake,
    render_driver,
    render_firmware,
    render_size_main,
)

__all__ = [
    "CModel",
    "CSources",
    "Layout",
    "generate",
    "layout",
    "render_arduino",
    "render_bridge",
    "render_cmake",
    "render_driver",
    "render_firmware",
    "render_size_main",
]
