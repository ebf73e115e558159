"""C code generation for plastic controllers (installed as ``wnchl.codegen``).

:func:`generate` turns a :class:`CModel` (plain data: sizes, rule table, options)
into the text of ``NAME.h`` and ``NAME.c``; the templates live in ``templates/``.
It knows nothing of policies or training: :mod:`wnchl.export` builds the CModel.
"""

from wnchl.codegen.generate import (
    CModel,
    CSources,
    Layout,
    generate,
    render_bridge,
    render_driver,
)

__all__ = ["CModel", "CSources", "Layout", "generate", "render_bridge", "render_driver"]
