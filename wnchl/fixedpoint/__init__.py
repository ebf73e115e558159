"""Integer fixed-point controllers: Q7 / Q15 activations, integer rules, integer sums.

:mod:`~wnchl.fixedpoint.formats` defines the formats, roundings and the tanh tables;
:mod:`~wnchl.fixedpoint.models` the numpy controllers (``policy.controller(arithmetic=
"fixed")``), which compute exactly what the C runtime's ``wnchl_kernel_fixed.h`` does.
"""

from wnchl.fixedpoint.formats import FORMATS, Format, get_format
from wnchl.fixedpoint.models import FixedHL, FixedNcHL, FixedWNcHL

__all__ = ["FORMATS", "FixedHL", "FixedNcHL", "FixedWNcHL", "Format", "get_format"]
