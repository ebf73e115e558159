"""The three plastic controllers, single and population-batched."""

from wnchl.models.base import PlasticBase
from wnchl.models.hl import HL
from wnchl.models.nchl import NcHL
from wnchl.models.wnchl import WNcHL

__all__ = ["HL", "NcHL", "PlasticBase", "WNcHL"]
