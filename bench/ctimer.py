"""Generated C timed inside C on the host: the C side of the codegen and scaling sections.

:func:`c_timer` compiles an export together with a small harness (:data:`HARNESS`: it
steps one or more states through a cycle of observations and records each step's
seconds with ``clock_gettime``), loads it through cffi and returns a zero-argument
callable giving one measurement of seconds per step: the 10th percentile of single
steps timed for ~``budget`` seconds, the statistic :func:`bench.common.low_time` uses
for Python, so the two compare alike on a shared machine (a preempted step measures the
scheduler, not the step). No Python runs between the steps being timed; the states stay
warm between measurements. Built with the flags of every host build of an export
(``wnchl.cbridge.STRICT + OPT``, :func:`host_flags`; :func:`c_timer` takes others).
"""

from __future__ import annotations

from collections.abc import Callable

import cffi
import numpy as np
from wnchl.codegen.generate import CModel, generate, render_bridge

import wnchl
from wnchl.cbridge import OPT, STRICT, build
from wnchl.export import to_cmodel

Timer = Callable[[], float]

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#include "NAME.h"

void NAME_bench_init(NAME_state_t *s, unsigned int p);
void NAME_bench_steps(NAME_state_t *s, unsigned int p, const NAME_real_t *obs,
    unsigned int n_obs, unsigned int steps, double *seconds);

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void NAME_bench_init(NAME_state_t *s, unsigned int p)
{
    unsigned int k;
    for (k = 0u; k < p; ++k) {
        NAME_init(&s[k]);
    }
}

/* seconds[t] = time of step t of all p states, divided by p (per controller). */
void NAME_bench_steps(NAME_state_t *s, unsigned int p, const NAME_real_t *obs,
    unsigned int n_obs, unsigned int steps, double *seconds)
{
    NAME_real_t act[NAME_N_OUT];
    unsigned int t, k;
    for (t = 0u; t < steps; ++t) {
        const NAME_real_t *o = obs + (t % n_obs) * NAME_N_IN;
        const double t0 = now();
        for (k = 0u; k < p; ++k) {
            (void)NAME_step(&s[k], o, act);
        }
        seconds[t] = (now() - t0) / (double)p;
    }
}
"""


def host_flags() -> tuple[str, ...]:
    """The flags of the timed build: those of every host build of an export."""
    return STRICT + OPT


class CStepper:
    """One export with the harness, loaded: ``batch`` states stepped in turn."""

    def __init__(self, cm: CModel, batch: int = 1, flags: tuple[str, ...] | None = None) -> None:
        n = cm.name
        files = dict(generate(cm).files)
        files[f"{n}_bridge.c"] = render_bridge(cm)
        files[f"{n}_bench.c"] = HARNESS.replace("NAME_N_", n.upper() + "_N_").replace("NAME", n)
        path = build(
            files,
            [f"{n}.c", f"{n}_bridge.c", f"{n}_bench.c"],
            kind="shared",
            output=f"lib{n}_bench.so",
            flags=host_flags() if flags is None else flags,
        )
        real = "float" if cm.dtype == "float32" else "double"
        self.dtype = np.dtype(np.float32 if cm.dtype == "float32" else np.float64)
        self.ffi = cffi.FFI()
        self.ffi.cdef(
            f"size_t {n}_state_size(void);\n"
            f"void {n}_bench_init(void *s, unsigned int p);\n"
            f"void {n}_bench_steps(void *s, unsigned int p, const {real} *obs, "
            f"unsigned int n_obs, unsigned int steps, double *seconds);\n"
            f"void {n}_state_load(void *s, const {real} *plastic, unsigned int head, "
            f"unsigned int filled);\n"
        )
        self.lib = self.ffi.dlopen(str(path))
        self.name, self.batch, self.real = n, batch, real
        self.n_in = cm.sizes[0]
        self.state_size = int(getattr(self.lib, f"{n}_state_size")())
        # double[] storage: aligned for either precision; states are sizeof apart.
        per = -(-self.state_size // 8)
        self._states = self.ffi.new("double[]", per * batch)
        self._per = per
        getattr(self.lib, f"{n}_bench_init")(self._states, batch)
        self._obs = np.zeros((1, self.n_in), dtype=self.dtype)
        self._secs = np.zeros(1)

    def load_plastic(self, k: int, plastic: np.ndarray, head: int = 0, filled: int = 0) -> None:
        """Overwrite state ``k``'s window (M_w, N) or weights (W,), as the verifier does."""
        buf = np.ascontiguousarray(plastic, dtype=self.dtype).ravel()
        ptr = self.ffi.cast("double *", self._states) + k * self._per
        fn = getattr(self.lib, f"{self.name}_state_load")
        fn(ptr, self.ffi.from_buffer(f"{self.real}[]", buf), head, filled)

    def set_observations(self, obs: np.ndarray) -> None:
        """The cycle of observations the steps read, (T, n_in)."""
        self._obs = np.ascontiguousarray(np.atleast_2d(obs), dtype=self.dtype)

    def steps(self, n: int) -> np.ndarray:
        """Seconds of each of ``n`` steps (per controller), timed in C."""
        if self._secs.size < n:
            self._secs = np.zeros(n)
        fn = getattr(self.lib, f"{self.name}_bench_steps")
        fn(
            self._states,
            self.batch,
            self.ffi.from_buffer(f"{self.real}[]", self._obs),
            self._obs.shape[0],
            n,
            self.ffi.from_buffer("double[]", self._secs),
        )
        return self._secs[:n].copy()


def low_steps(stepper: CStepper, *, budget: float = 0.03, q: float = 10.0) -> Timer:
    """One measurement of seconds per step: the q-th percentile of single steps timed
    for ~``budget`` seconds (at least 5), like :func:`bench.common.low_time`."""
    first = stepper.steps(3)
    per = max(float(np.median(first)) * stepper.batch, 1e-7)
    n = int(min(max(5, budget / per), 100_000))
    return lambda: float(np.percentile(stepper.steps(n), q))


def c_timer(
    policy: wnchl.Policy,
    *,
    dtype: str = "float64",
    batch: int = 1,
    obs: np.ndarray | None = None,
    name: str = "bench_c",
    variant: str = "lowrank",
    plastic: np.ndarray | None = None,
    flags: tuple[str, ...] | None = None,
) -> Timer:
    """Seconds per step of ``policy``'s export (``dtype``), ``batch`` states stepped in
    turn, through the observation cycle ``obs`` (default: one vector of zeros).
    ``plastic``: a window or weights loaded into every state first (WNcHL: a full one).
    ``flags``: compiler flags other than the host build's."""
    cm = to_cmodel(policy, name=name, dtype=dtype, variant=variant)
    st = CStepper(cm, batch, flags)
    if obs is not None:
        st.set_observations(obs)
    if plastic is not None:
        full = plastic.shape[0] if policy.model == "wnchl" else 0
        for k in range(batch):
            st.load_plastic(k, plastic, 0, full)
    return low_steps(st)
