"""The float32 tanh of the generated C (``wnchl_tanh_f32`` in c_runtime/wnchl_math.h).

``python tools/tanh32.py fit``   refits its two polynomials (least squares on Chebyshev
                                 nodes; the coefficients the header holds, as C hex floats)
``python tools/tanh32.py check`` compiles the header's function (host build flags, both
                                 the vector and the scalar form) and measures its error
                                 against float64 tanh on every float in [2^-14, 9.5]
                                 (~150 M values), and the two forms' bits on every
                                 7th float32 bit pattern (~3 min in all).

The header's comment quotes the figures ``check`` prints (max 1.6 ulp; numpy's own float32
tanh: 1.4); tests/test_codegen.py checks a sample of the same floats.
"""

from __future__ import annotations

import sys
import time

import numpy as np

SMALL = 0.625  # below: x + x^3 P(x^2); above: 1 - 2 / (2^t + 1)


def fit_small(degree: int = 5) -> np.ndarray:
    """P with tanh(x) ~ x + x^3 P(x^2) on (0, SMALL), weighted to the relative error."""
    k = np.arange(4000)
    x = SMALL * (np.cos(np.pi * (k + 0.5) / k.size) + 1) / 2 + 1e-6
    s = x * x
    w = x**3 / np.tanh(x)
    a = np.stack([s**j for j in range(degree)], 1)
    coef, *_ = np.linalg.lstsq(a * w[:, None], (np.tanh(x) - x) / x**3 * w, rcond=None)
    return coef


def fit_exp2(degree: int = 6) -> np.ndarray:
    """Q with 2^f ~ Q(f) on [-1/2, 1/2], relative error."""
    k = np.arange(4000)
    f = 0.5 * np.cos(np.pi * (k + 0.5) / k.size)
    a = np.stack([f**j for j in range(degree + 1)], 1)
    coef, *_ = np.linalg.lstsq(a / np.exp2(f)[:, None], np.ones_like(f), rcond=None)
    return coef


def c_hex(v: float) -> str:
    """A float32 value as a C hex float literal (exact)."""
    h = float(np.float32(v)).hex()  # e.g. -0x1.5555360000000p-2
    sign, rest = ("-", h[1:]) if h.startswith("-") else ("", h)
    mant, exp = rest.split("p")
    return f"{sign}{mant.rstrip('0').rstrip('.')}p{exp}f"


C_SOURCE = """#include <stddef.h>
#include "wnchl_math.h"
void tanh_all(const float *restrict x, float *restrict y, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        y[i] = wnchl_tanh_f32(x[i]);
    }
}
"""


def c_tanh(scalar: bool = False):
    """``wnchl_tanh_f32`` over a float32 array, built as the host builds exports."""
    import cffi
    from wnchl.c_runtime import read

    from wnchl.cbridge import OPT, STRICT, build

    flags = STRICT + OPT + (("-DWNCHL_TANH_SCALAR",) if scalar else ())
    files = {"tanh_all.c": C_SOURCE, "wnchl_math.h": read("wnchl_math.h")}
    so = build(files, ["tanh_all.c"], kind="shared", output="libtanh32.so", flags=flags)
    ffi = cffi.FFI()
    ffi.cdef("void tanh_all(const float *x, float *y, size_t n);")
    lib = ffi.dlopen(str(so))

    def run(x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float32)
        y = np.empty_like(x)
        lib.tanh_all(ffi.from_buffer("float[]", x), ffi.from_buffer("float[]", y), x.size)
        return y

    run.lib = lib  # keep the library alive with the function
    return run


def ulp_error(got: np.ndarray, x: np.ndarray) -> np.ndarray:
    """|got - tanh(x)| in units of the float32 spacing at tanh(x) (float64 reference)."""
    want = np.tanh(x.astype(np.float64))
    ulp = np.spacing(np.abs(want).astype(np.float32)).astype(np.float64)
    return np.abs(got.astype(np.float64) - want) / ulp


def floats_between(lo: float, hi: float, every: int = 1, chunk: int = 1 << 24):
    """Every ``every``-th positive float32 in [lo, hi), in chunks."""
    a, b = (int(v) for v in np.array([lo, hi], dtype=np.float32).view(np.int32))
    for start in range(a, b, chunk * every):
        yield np.arange(start, min(start + chunk * every, b), every, dtype=np.int32).view(
            np.float32
        )


def check() -> int:
    tanh = c_tanh()
    t0 = time.perf_counter()
    worst = (0.0, 0.0)
    numpy_worst = 0.0
    for x in floats_between(2.0**-14, 9.5):
        u = ulp_error(tanh(x), x)
        i = int(np.argmax(u))
        worst = max(worst, (float(u[i]), float(x[i])))
        numpy_worst = max(numpy_worst, float(ulp_error(np.tanh(x), x).max()))
    print(f"max error {worst[0]:.3f} ulp at x = {worst[1]!r} (numpy float32: {numpy_worst:.3f})")
    bits = np.arange(0, 2**32, 7, dtype=np.uint64).astype(np.uint32).view(np.float32)
    a, b = tanh(bits), c_tanh(scalar=True)(bits)
    same = (a.view(np.uint32) == b.view(np.uint32)) | (np.isnan(a) & np.isnan(b))
    print(f"vector vs scalar form: {int((~same).sum())} of {bits.size} differ")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0 if same.all() and worst[0] <= 1.6 else 1


def main(argv: list[str]) -> int:
    if argv == ["fit"]:
        print("P (s^0 .. s^4, s = x^2):", ", ".join(c_hex(v) for v in fit_small()))
        print("2^f (f^0 .. f^6):", ", ".join(c_hex(v) for v in fit_exp2()))
        return 0
    if argv == ["check"]:
        return check()
    print(__doc__.splitlines()[0], "\nusage: python tools/tanh32.py fit|check", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
