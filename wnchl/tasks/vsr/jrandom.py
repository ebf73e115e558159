"""A bit-exact port of ``java.util.Random`` (the parts the VSR terrain needs).

The Java VSR simulator draws its hills with ``new Random(seed).nextGaussian()``;
porting the 48-bit LCG and the polar method lets ``hilly-H-W-SEED`` give the
same profile here as there.
"""

from __future__ import annotations

import math
import struct

_MULT = 0x5DEECE66D
_ADD = 0xB
_MASK = (1 << 48) - 1
_DOUBLE_UNIT = 1.0 / (1 << 53)


class JavaRandom:
    """``java.util.Random``: ``next_int``, ``next_double``, ``next_gaussian``."""

    def __init__(self, seed: int) -> None:
        self.set_seed(seed)

    def set_seed(self, seed: int) -> None:
        """Same scrambling as Java's ``setSeed``; clears the cached Gaussian."""
        self._seed = (int(seed) ^ _MULT) & _MASK
        self._next_gaussian: float | None = None

    def _next(self, bits: int) -> int:
        self._seed = (self._seed * _MULT + _ADD) & _MASK
        r = self._seed >> (48 - bits)
        # Java returns a signed 32-bit int.
        return r - (1 << 32) if r >= (1 << 31) else r

    def next_int(self) -> int:
        """A uniform signed 32-bit int, as ``nextInt()``."""
        return self._next(32)

    def next_double(self) -> float:
        """Uniform in [0, 1) with 53 random bits, as ``nextDouble()``."""
        return ((self._next(26) << 27) + self._next(27)) * _DOUBLE_UNIT

    def next_gaussian(self) -> float:
        """Standard normal by Marsaglia's polar method, as ``nextGaussian()`` (pairs cached)."""
        if self._next_gaussian is not None:
            g, self._next_gaussian = self._next_gaussian, None
            return g
        while True:
            v1 = 2.0 * self.next_double() - 1.0
            v2 = 2.0 * self.next_double() - 1.0
            s = v1 * v1 + v2 * v2
            if 0.0 < s < 1.0:
                break
        # Java uses StrictMath.log (fdlibm), which differs from libm's log in the last
        # bit for some arguments; sqrt is correctly rounded in both.
        multiplier = math.sqrt(-2.0 * fdlibm_log(s) / s)
        self._next_gaussian = v2 * multiplier
        return v1 * multiplier


_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01


def fdlibm_log(x: float) -> float:
    """Natural log of a positive finite ``x``, bit-for-bit as fdlibm's ``__ieee754_log``."""
    if not (x > 0.0) or math.isinf(x):
        return math.log(x) if x > 0.0 else (-math.inf if x == 0.0 else math.nan)
    bits = struct.unpack("<Q", struct.pack("<d", x))[0]
    hx = bits >> 32
    lx = bits & 0xFFFFFFFF
    k = 0
    if hx < 0x00100000:  # subnormal: scale up by 2**54
        k -= 54
        x *= 1.80143985094819840000e16
        bits = struct.unpack("<Q", struct.pack("<d", x))[0]
        hx = bits >> 32
        lx = bits & 0xFFFFFFFF
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = struct.unpack("<d", struct.pack("<Q", ((hx | (i ^ 0x3FF00000)) << 32) | lx))[0]
    k += i >> 20
    f = x - 1.0
    dk = float(k)
    if (0x000FFFFF & (2 + hx)) < 3:  # |f| < 2**-20
        if f == 0.0:
            return 0.0 if k == 0 else dk * _LN2_HI + dk * _LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
        return f - r if k == 0 else dk * _LN2_HI - ((r - dk * _LN2_LO) - f)
    s = f / (2.0 + f)
    z = s * s
    i = hx - 0x6147A
    w = z * z
    j = 0x6B851 - hx
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    i |= j
    r = t2 + t1
    if i > 0:
        hfsq = 0.5 * f * f
        if k == 0:
            return f - (hfsq - s * (hfsq + r))
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)
    if k == 0:
        return f - s * (f - r)
    return dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f)
