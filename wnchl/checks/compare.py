"""The one tolerance table of every C-vs-Python check, and the comparisons that use it.

Host checks (:mod:`wnchl.checks.verify`) and emulator replays
(:mod:`wnchl.checks.on_target`) judge actions with the same numbers:

- float64: ``ACTION_ABS["float64"]`` = 1e-9, free running. Same operations in the same
  precision; what is left is summation order (numpy pairwise / BLAS vs C loops).
- float32: ``ACTION_ABS["float32"]`` = 1e-4. Both sides round at ε ≈ 6e-8 but sum in
  different orders, so one dot product of n <= 256 terms differs by up to ~n·ε·Σ|terms|,
  ~1e-5 for activations in [-1, 1]; a semantic error shows up at 1e-3 or more. On the
  host the figure is the *one-step* error with the C state synced to Python's (free
  running, float32 rounding feeds back through the plastic state and grows: Python
  float32 vs Python float64 drifts to 1e-3 over 1000 Ant steps); where large NcHL
  weights make float32 itself miss 1e-4 on one step, C's largest one-step error must stay
  within ``FLOAT32_NUMPY_FACTOR`` x numpy float32's (:func:`one_step_excess`). A replay
  on a target runs freely, so there the bound is the larger of 1e-4 and
  ``FLOAT32_FLOOR_FACTOR`` x the drift of Python float32 vs float64 on the same
  observations (the *rounding floor*).
- int8 (Q7): at most ``QUANT_MAX_LSB`` steps of 2^-7 anywhere and at least
  ``QUANT_MIN_EQUAL`` of the action values exactly equal (float32 sums in another order
  can put a value on the other side of a Q7 step). int16 (Q15): a step (3e-5) is within
  float32 rounding noise, so gated like float32 (with ``QUANT_MAX_LSB`` steps of 2^-15
  as the floor).
- float64 lockstep on a real policy: summation order alone moves trained policies' actions
  by far more than 1e-9 (NcHL weights reach 1e3), so the bound is the larger of
  ``ACTION_ABS["float64"]`` and ``LOCKSTEP_FLOOR_FACTOR`` x the *measured rounding floor*:
  the largest drift from Python of the same Python model with its hidden neurons
  permuted (every hidden sum in another order), over a few permutations and the batched
  path (:mod:`wnchl.checks.floor`), all fed the same observations. A correct export
  lands within a few floors; one rule off by 1e-6 relative lands orders of magnitude out
  on a policy whose own dynamics do not amplify rounding. A policy that amplifies it
  (a chaotic plastic controller: its floor reaches 1e-2 or more) is checked far less
  sharply by this bound.
- fixed point: C and Python compute the same integers, so every action is bit-identical
  (``FIXED_ACTION_ABS`` = 0) and every closed-loop episode ends with exactly Python's
  fitness and step count (no chaos excuse).
- closed-loop fitness (float): relative difference ``|Δf| / max(1, |f|)`` <=
  ``FITNESS_REL``, unless the episode is *chaotic* (a Python run perturbed at the lockstep
  deviation diverges too, see :mod:`wnchl.checks.verify`). Chaotic episodes are judged
  together: C's and Python's fitness over the N episodes must be equivalent by TOST
  (``tost`` of :mod:`wnchl.experiments.stats`, α = ``CLOSED_LOOP_ALPHA``) within
  ``CLOSED_LOOP_EQUIV_STD`` standard deviations of both samples' fitness taken together.
  An equivalence test needs episodes: with fewer than ``CLOSED_LOOP_MIN_EPISODES`` the
  verdict is "inconclusive" (reported, and the report says how many episodes to run).
  ``OBS_MATCH_ABS``: an observation of the C closed loop "matches" Python's when every
  value is within it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ACTION_ABS: dict[str, float] = {"float64": 1e-9, "float32": 1e-4}
FIXED_ACTION_ABS = 0.0
LOCKSTEP_FLOOR_FACTOR = 4.0
# float32 C's largest synced one-step error may reach this multiple of numpy float32's
# (see one_step_excess).
FLOAT32_NUMPY_FACTOR = 16.0
FITNESS_REL: dict[str, float | None] = {"float64": 1e-6, "float32": 1e-4}
CLOSED_LOOP_ALPHA = 0.05
CLOSED_LOOP_EQUIV_STD = 1.0
CLOSED_LOOP_MIN_EPISODES = 20
FLOAT32_FLOOR_FACTOR = 4.0
QUANT_MAX_LSB = 4
QUANT_MIN_EQUAL = 0.9
OBS_MATCH_ABS = 1e-6
QBITS = {"int8": 7, "int16": 15}


def max_abs_diff(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| in float64 (0 for empty inputs, inf when anything is not finite)."""
    d = float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)), initial=0.0))
    return d if np.isfinite(d) else float("inf")


def rel_diff(a: float, b: float) -> float:
    """``|a - b| / max(1, |b|)``: the closed-loop fitness comparison (inf if not finite)."""
    d = abs(a - b) / max(1.0, abs(b))
    return d if np.isfinite(d) else float("inf")


def bit_equal_fraction(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of values whose bytes are identical (``a`` and ``b``: same shape, dtype)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    if a.shape != b.shape or a.dtype != b.dtype:
        raise ValueError(f"cannot compare {a.shape} {a.dtype} with {b.shape} {b.dtype} bitwise")
    if a.size == 0:
        return 1.0
    av, bv = a.view(np.uint8).reshape(a.size, -1), b.view(np.uint8).reshape(b.size, -1)
    return float(np.mean(np.all(av == bv, axis=1)))


@dataclass(frozen=True)
class ActionComparison:
    """Free-running actions of C against Python fed the same observations."""

    max_abs: float
    equal_fraction: float
    tolerance: str  # the bound applied, in words
    failures: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.failures


def compare_actions(
    got: np.ndarray,
    want: np.ndarray,
    *,
    dtype: str,
    activation_dtype: str = "float",
    floor: float | None = None,
    arithmetic: str = "float",
) -> ActionComparison:
    """Judge free-running ``got`` (C) against ``want`` (Python) with the table above.

    ``floor``: float32 only, max |Python float32 - Python float64| on the same
    observations (the drift float32 itself causes). Fixed arithmetic: bit-identical.
    """
    mx = max_abs_diff(got, want)
    diff = np.abs(np.asarray(got, np.float64) - np.asarray(want, np.float64))
    eq = float(np.mean(diff == 0)) if diff.size else 1.0
    fails: list[str] = []
    if arithmetic == "fixed":
        tol = "bit-identical (fixed point: the same integers as Python)"
        if not (mx <= FIXED_ACTION_ABS and eq == 1.0):
            fails.append(
                f"{100 * (1 - eq):.2f}% of action values differ (max|Δa| {mx:.3e}); "
                "fixed point must be bit-identical"
            )
    elif activation_dtype == "int8":
        lsb = 2.0 ** -QBITS["int8"]
        tol = (
            f"<= {QUANT_MAX_LSB} LSB ({QUANT_MAX_LSB * lsb:g}) and >= "
            f"{100 * QUANT_MIN_EQUAL:g}% equal"
        )
        if not mx <= QUANT_MAX_LSB * lsb:
            fails.append(f"max|Δa| {mx:.3e} > {QUANT_MAX_LSB} LSB")
        if eq < QUANT_MIN_EQUAL:
            fails.append(f"only {100 * eq:.1f}% of action values equal")
    elif activation_dtype == "int16":
        bound = max(ACTION_ABS["float32"], QUANT_MAX_LSB * 2.0 ** -QBITS["int16"])
        tol = f"<= {bound:.2e} (Q15 step 3.1e-05 is within float32 rounding noise)"
        if not mx <= bound:
            fails.append(f"max|Δa| {mx:.3e} > {bound:.2e}")
    elif dtype == "float32":
        bound = max(ACTION_ABS["float32"], FLOAT32_FLOOR_FACTOR * (floor or 0.0))
        tol = (
            f"<= {bound:.2e} (max of {ACTION_ABS['float32']:g} and "
            f"{FLOAT32_FLOOR_FACTOR:g} x float32 drift)"
        )
        if not mx <= bound:
            fails.append(f"max|Δa| {mx:.3e} > {bound:.2e}")
    else:
        bound = ACTION_ABS["float64"]
        tol = f"<= {bound:g}"
        if not mx <= bound:
            fails.append(f"max|Δa| {mx:.3e} > {bound:g}")
    return ActionComparison(mx, eq, tol, fails)


def one_step_excess(c_error: float, numpy_error: float) -> float:
    """float32, state synced: how far C's largest one-step error over an episode exceeds
    its allowance (<= 0 passes).

    The allowance is 1e-4, or ``FLOAT32_NUMPY_FACTOR`` x numpy float32's own largest
    one-step error when that is larger (large plastic state: no float32 code can then
    reach 1e-4). Both are episode maxima: step by step, two correct float32 codes beat
    each other about half the time (a trained VSR worm: C 8.5e-4, numpy 7.7e-4), so a
    per-step "no worse than numpy" failed correct exports. The factor is 16 because the
    C adds its sums in one fixed scalar order (its bits must not depend on the vector
    width), where numpy's BLAS adds blocks of partial sums, which in float32 is several
    times more accurate on long sums: the WNcHL C's error was 0.7x-6.9x numpy's on
    `zoo:ant-medium-wnchl2` (4 episodes). 16x still flags an error of another order (a
    float32 overflow, a wrong scale), and the float64 build of the same export, free
    running against the rounding floor, pins the semantics.
    """
    return c_error - max(ACTION_ABS["float32"], FLOAT32_NUMPY_FACTOR * numpy_error)
