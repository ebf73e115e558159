"""Integer formats of the fixed-point controllers: scales, rounding, tables (one source).

A value in *format f* is an integer ``v`` standing for the real ``v / 2**f``. Two
controller formats exist, named by the activation type:

=========  ====  =============  ==================  ===========  =====================
format     B     activations    rules               post terms   tanh input (F_z)
=========  ====  =============  ==================  ===========  =====================
``int8``   7     Q7, int8       int8, Q(f_c)        int16        Q7, direct table
``int16``  15    Q15, int16     int16, Q(f_c)       int32        Q16, linear interpolation
=========  ====  =============  ==================  ===========  =====================

Activations are symmetric: integers in ``[-(2**B - 1), 2**B - 1]`` (±127 / 128 in Q7),
so the product of two of them never reaches ``2**(2B)``. Everything the Python model
and the C runtime compute is defined here, in integers, with two roundings:

- :func:`shr` (``>>``): floor division by ``2**s`` (a left shift for ``s < 0``);
- :func:`rnd`: round half up, ``shr(v + 2**(s - 1), s)``.

The tanh tables are computed once here from :func:`math.tanh` and written into every
export by the code generator, so Python and C use the same data (tests check that no
entry sits within 1e-6 of a rounding tie, i.e. any correct tanh gives the same table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from wnchl.errors import WnchlError

# Observations are clamped to ±OBS_CLAMP before conversion (tanh inputs: every table is
# saturated well before; identity inputs are clamped to the activation range instead).
OBS_CLAMP = 8.0
# Plastic weights of HL / NcHL: int32 in Q16 (±32768, resolution 1.5e-5), saturating.
WEIGHT_FRAC = 16
WEIGHT_MAX = 2**31 - 1
# Rule exponents are clamped to [F_LO, 2B]: |r| <= RULE_BOUND (1e3) still fits int8 at 2^-3.
F_LO = -3


@dataclass(frozen=True)
class Format:
    """One fixed-point controller format (see the module docstring)."""

    name: str
    bits: int  # B: activations are Q(B)
    wide_bits: int  # post-side operands (int16 / int32)
    zfrac: int  # tanh input format F_z
    interp_bits: int  # 0: direct table; > 0: linear interpolation between entries 2^k apart

    @property
    def scale(self) -> int:
        return 1 << self.bits

    @property
    def amax(self) -> int:
        """Largest activation (and rule) magnitude: 2^B - 1."""
        return (1 << self.bits) - 1

    @property
    def wide_limit(self) -> int:
        """Post operands lie in [-wide_limit, wide_limit - 1] (one bit of headroom)."""
        return 1 << (self.wide_bits - 2)

    @property
    def sum_bits(self) -> int:
        """Width of the layer sums (int32 for Q7, int64 for Q15: 30-bit products)."""
        return 32 if self.bits == 7 else 64

    @property
    def f_hi(self) -> int:
        return 2 * self.bits

    @property
    def phi_cap(self) -> int:
        """Largest post-term format Φ (keeps the final shift below the operand width)."""
        return self.zfrac + self.wide_bits - 2

    @cached_property
    def tanh_table(self) -> np.ndarray:
        """int64 table: direct (Q7) or interpolation knots (Q15), tanh of non-negative z."""
        return _tanh_table(self)

    @cached_property
    def signed_table(self) -> np.ndarray:
        """Direct tables only: tanh of every z in [-zmax, zmax] (index z + zmax)."""
        t = self.tanh_table
        return np.concatenate([-t[:0:-1], t])

    @property
    def zmax(self) -> int:
        """|z| in format F_z above which tanh is saturated (the last table entry)."""
        t = self.tanh_table
        return (len(t) - 1) << self.interp_bits


def _tanh_table(fmt: Format) -> np.ndarray:
    step = 2.0 ** -(fmt.zfrac - fmt.interp_bits)  # z spacing of the entries
    vals = []
    i = 0
    while True:
        y = math.tanh(i * step) * fmt.scale
        v = min(fmt.amax, math.floor(y + 0.5))
        vals.append(v)
        if v == fmt.amax:
            break
        i += 1
    return np.array(vals, dtype=np.int64)


FORMATS = {
    "int8": Format("int8", bits=7, wide_bits=16, zfrac=7, interp_bits=0),
    "int16": Format("int16", bits=15, wide_bits=32, zfrac=16, interp_bits=10),
}


def get_format(activation_dtype: str) -> Format:
    if activation_dtype not in FORMATS:
        raise WnchlError(
            f"fixed arithmetic stores activations as int8 or int16 (Q7 / Q15), "
            f"got {activation_dtype!r}"
        )
    return FORMATS[activation_dtype]


# ---- rounding ------------------------------------------------------------------------


def shr(v: np.ndarray, s: int | np.ndarray) -> np.ndarray:
    """floor(v / 2^s) for s >= 0, v * 2^-s for s < 0 (int64; s scalar or broadcastable)."""
    if np.ndim(s) == 0:
        s = int(s)
        return v >> min(s, 62) if s >= 0 else v << -s
    s = np.asarray(s, dtype=np.int64)
    right = np.minimum(np.maximum(s, 0), 62)
    left = np.maximum(-s, 0)
    return np.where(s >= 0, v >> right, v << left)


def rnd(v: np.ndarray, s: int | np.ndarray) -> np.ndarray:
    """Round half up: floor(v / 2^s + 1/2) for s > 0; exact for s <= 0."""
    if np.ndim(s) == 0:
        s = int(s)
        if s <= 0:
            return shr(v, s)
        if s > 62:
            return np.zeros_like(v)
        return (v + (1 << (s - 1))) >> s
    s = np.asarray(s, dtype=np.int64)
    half = np.where(s > 0, np.left_shift(1, np.minimum(np.maximum(s - 1, 0), 61)), 0)
    return shr(v + half, s)


def bitlen(v: np.ndarray) -> np.ndarray:
    """Number of bits of |v| (0 for 0), int64 input, exact for |v| < 2^53."""
    _, e = np.frexp(np.abs(v).astype(np.float64))
    return e.astype(np.int64)


# ---- quantisers ----------------------------------------------------------------------


def rule_exponent(values: np.ndarray, fmt: Format) -> np.ndarray:
    """f_c per column (and member): the largest f with max|r|·2^f <= 2^B - 1, in [-3, 2B].

    ``values`` is (..., rows); the result has shape (...).
    """
    m = np.max(np.abs(values), axis=-1)
    with np.errstate(divide="ignore"):
        f = np.floor(np.log2(fmt.amax / np.where(m > 0, m, 1.0)))
    f = np.where(m > 0, f, fmt.f_hi)
    return np.clip(f, F_LO, fmt.f_hi).astype(np.int64)


def quantise(values: np.ndarray, f: np.ndarray, fmt: Format) -> np.ndarray:
    """round(r·2^f) clipped to ±(2^B - 1); f broadcast over the last axis."""
    q = np.rint(np.asarray(values, np.float64) * np.exp2(np.asarray(f)[..., None]))
    return np.clip(q, -fmt.amax, fmt.amax).astype(np.int64)


def quantise_weights(w: np.ndarray) -> np.ndarray:
    """Real weights -> int32-range integers in Q16 (W⁰ tables)."""
    q = np.rint(np.asarray(w, np.float64) * 2.0**WEIGHT_FRAC)
    return np.clip(q, -WEIGHT_MAX, WEIGHT_MAX).astype(np.int64)


def observations(
    obs: np.ndarray, fmt: Format, input_activation: str
) -> tuple[np.ndarray, np.ndarray]:
    """Layer 0 from float observations: (activations int64, non-finite count per row).

    Each value is taken as float32 (as the C step receives it); a non-finite one is used
    as 0 and counted; |v| is clamped (to OBS_CLAMP for tanh, 1 for identity) and rounded
    *exactly*, q = floor(|v|·2^k + 1/2) (k = F_z or B), then mapped by the tanh table
    (tanh) or clipped to ±(2^B - 1) (identity), with v's sign. The C step computes the
    same q from the bits of the float (no floating point); here float64 holds it exactly.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        v = np.asarray(obs).astype(np.float32)
    finite = np.isfinite(v)
    bad = np.count_nonzero(~finite, axis=-1)
    v = np.where(finite, v, np.float32(0.0))
    a = np.abs(v).astype(np.float64)
    if input_activation == "tanh":
        z = np.floor(np.minimum(a, OBS_CLAMP) * 2.0**fmt.zfrac + 0.5).astype(np.int64)
        out = tanh_unsigned(z, fmt)
    else:
        q = np.floor(np.minimum(a, 1.0) * fmt.scale + 0.5).astype(np.int64)
        out = np.minimum(q, fmt.amax)
    return np.where(np.signbit(v), -out, out), bad


def tanh_unsigned(z: np.ndarray, fmt: Format) -> np.ndarray:
    """tanh of z >= 0 (format F_z) in Q(B), from the table."""
    t = fmt.tanh_table
    last = len(t) - 1
    if fmt.interp_bits == 0:
        return t[np.minimum(z, last)]
    k = fmt.interp_bits
    i = np.minimum(z >> k, last)
    frac = np.where(z >> k >= last, 0, z & ((1 << k) - 1))
    nxt = t[np.minimum(i + 1, last)]
    return t[i] + rnd((nxt - t[i]) * frac, k)


def tanh_fixed(z: np.ndarray, fmt: Format) -> np.ndarray:
    """Odd-symmetric table tanh of z (format F_z, any sign, |z| <= zmax) in Q(B)."""
    if fmt.interp_bits == 0:  # direct: one lookup in the table mirrored around 0
        return fmt.signed_table[z + fmt.zmax]
    y = tanh_unsigned(np.abs(z), fmt)
    return np.where(z < 0, -y, y)


def to_zfrac(two_z: np.ndarray, s: int | np.ndarray, fmt: Format) -> np.ndarray:
    """2z in format Φ -> z in format F_z (s = Φ + 1 - F_z), saturated to ±zmax."""
    zmax = fmt.zmax
    if np.ndim(s) == 0 and int(s) >= 0:
        return np.clip(rnd(two_z, s), -zmax, zmax)
    s = np.asarray(s, dtype=np.int64)
    lim = (zmax >> np.minimum(np.maximum(-s, 0), 62)) + 1  # beyond: saturated anyway
    pre = np.where(s < 0, np.clip(two_z, -lim, lim), two_z)
    return np.clip(rnd(pre, s), -zmax, zmax)
