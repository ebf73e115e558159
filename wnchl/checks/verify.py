"""Host checks that the exported C does what the Python controller does, on a task.

:func:`verify` runs a policy's Python and C controllers on a task: *lockstep* (one
observation stream, produced by the Python controller, fed to both; max |Δaction|)
and *closed loop* (the C controller alone drives the simulator; fitness vs Python).
The C runs through the cffi bridge (:mod:`wnchl.cbridge`); the tolerances and why they
are what they are: :mod:`wnchl.checks.compare`.

Float exports: the float64 lockstep bound is measured on the policy (its rounding
floor, :mod:`wnchl.checks.floor`). A closed-loop fitness difference over the tolerance
is *chaotic*, not by itself a failure, when a Python run with its actions perturbed at
the lockstep deviation also diverges: no two implementations that round differently
could then agree (seen on the Ant: a 1e-15 action perturbation changes a 200-step
fitness from 1.2 to 28). Chaotic episodes are judged together, by a TOST equivalence
test of C's against Python's fitness over the episodes (:mod:`wnchl.checks.compare`).

Fixed-point exports (``arithmetic="fixed"``) compute Python's integers: every lockstep
action must be bit-identical and every closed-loop episode must end with exactly
Python's fitness and step count.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.cbridge import CController, load_library
from wnchl.checks.compare import (
    ACTION_ABS,
    CLOSED_LOOP_ALPHA,
    CLOSED_LOOP_EQUIV_STD,
    CLOSED_LOOP_MIN_EPISODES,
    FITNESS_REL,
    FIXED_ACTION_ABS,
    FLOAT32_NUMPY_FACTOR,
    LOCKSTEP_FLOOR_FACTOR,
    OBS_MATCH_ABS,
    max_abs_diff,
    one_step_excess,
    rel_diff,
)
from wnchl.checks.floor import floor_controllers
from wnchl.codegen.generate import generate
from wnchl.errors import WnchlError
from wnchl.export import MemoryReport, memory_report, to_cmodel
from wnchl.progress import Progress, Ticking
from wnchl.tasks.base import Task, make_task
from wnchl.tasks.runner import Controller, run_episode

if TYPE_CHECKING:
    from wnchl.policy import Policy


class VerifyError(WnchlError):
    """A policy and task that cannot be verified together."""


def python_plastic_state(ctrl: Controller) -> tuple[np.ndarray, int, int] | None:
    """(plastic values, head, filled) of a single Python controller, in C's layout.

    Returns None for controllers that do not expose their state (then no sync).
    """

    def single(a: Any, ndim: int) -> np.ndarray:
        a = np.asarray(a)
        return a[0] if a.ndim == ndim + 1 else a  # drop a population axis of 1

    model: Any = ctrl  # the plastic state is not part of the Controller protocol
    if hasattr(model, "window") and hasattr(model, "filled"):
        return single(model.window, 2), int(model.head), int(model.filled)
    if hasattr(model, "weights"):
        return np.concatenate([single(w, 2).ravel() for w in model.weights]), 0, 0
    return None


def _given(x: float | None) -> float:
    """A figure that the branch using it guarantees was measured."""
    assert x is not None
    return x


@dataclass
class EpisodeCheck:
    """One episode. Deviations are max |Δaction| over every step.

    lockstep_max_abs: C and Python (same precision) fed the same observations, each
    running freely (the gated figure for float64).
    float32 only: before every step the C state is set to Python's, then
    lockstep_synced_max_abs = C float32 vs C float64 on that state (C's own one-step
    rounding error) and numpy_synced_max_abs = Python float32 vs the same float64
    step (numpy's). The episode passes when C's largest error is <= 1e-4, or within
    16x numpy's largest (large plastic weights make |z| large, and float32 rounding of z
    grows with it: no float32 code can then reach 1e-4). float32_floor_max_abs:
    Python float32 vs Python float64, free running: the drift float32 itself causes.
    float32_excess: C's largest one-step error minus its allowance (<= 0 passes; see
    :func:`wnchl.checks.compare.one_step_excess`).
    float64_lockstep_max_abs (float32 only): the same export in float64 vs Python
    float64, free running, gated at 1e-9: the float32 check alone compares C with C,
    so this pins the semantics.
    float64_synced_max_abs: a float64 C set to Python float64's state at every step and
    advanced by one C step (its update), vs Python's next step (its forward pass on that
    update): the float64 error of one update and one forward pass, free of drift. A
    trained plastic policy's weights (1e3 and more) can amplify a rounding difference
    until the free-running drift leaves its floor on one trajectory and not on the next
    (the floor's reorderings change sums, not the update's arithmetic); the float64 bound
    is then met by this figure instead (<= 1e-9: the same function, step by step).
    closed_loop_matched_steps: closed-loop steps whose observation equals Python's
    closed-loop observation to 1e-6 (a chaotic simulator diverges after some steps).
    lockstep_floor_max_abs: the largest drift from Python float64 of the same model with
    its hidden neurons permuted (several permutations) or batched, fed the same
    observations: the rounding floor the float64 bound scales.
    chaotic: the fitnesses differed and a Python run whose actions were perturbed by
    the lockstep deviation also differed from Python by more than the tolerance:
    the simulator amplifies rounding, so the closed-loop fitness cannot be judged.
    """

    seed: int
    steps_python: int
    steps_c: int
    fitness_python: float
    fitness_c: float
    fitness_rel_diff: float
    lockstep_max_abs: float
    lockstep_synced_max_abs: float | None
    numpy_synced_max_abs: float | None
    float32_floor_max_abs: float | None
    float32_excess: float | None
    float64_lockstep_max_abs: float | None
    closed_loop_matched_steps: int
    chaotic: bool | None
    fitness_perturbed_python: float | None
    nonfinite_obs: int
    lockstep_floor_max_abs: float | None = None  # Python vs Python reordered (float64 floor)
    float64_synced_max_abs: float | None = None  # float64, one step on from Python's state
    lockstep_unequal_values: int = 0  # action values whose bits differ (fixed: must be 0)
    nonfinite_obs_python: int = 0


@dataclass
class VerifyReport:
    task: str
    model: str
    dtype: str
    mw: int | None
    episodes: list[EpisodeCheck]
    lockstep_max_abs: float  # the gated lockstep figure (synced one-step for float32)
    lockstep_tol: float
    fitness_max_rel_diff: float
    fitness_rel_tol: float | None
    passed: bool
    memory: MemoryReport
    failures: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    arithmetic: str = "float"
    activation_dtype: str = "float"
    lockstep_floor: float | None = None  # the measured float64 rounding floor
    closed_loop_verdict: str = (
        "exact"  # exact | within tolerance | equivalent | inconclusive | failed
    )
    closed_loop_tost_p: float | None = None

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["memory"] = self.memory.as_dict()
        return d

    def to_text(self) -> str:
        how = "integer fixed point, " + self.activation_dtype if self.arithmetic == "fixed" else ""
        lines = [
            f"verify: {self.model}{f' M_w={self.mw}' if self.mw else ''} "
            f"{how or self.dtype} on {self.task}, {len(self.episodes)} episode(s)"
        ]
        for e in self.episodes:
            extra = ""
            if e.lockstep_synced_max_abs is not None:
                extra = (
                    f"; synced one-step error C {e.lockstep_synced_max_abs:.2e}, "
                    f"numpy {e.numpy_synced_max_abs:.2e}; "
                    f"float32 drift floor {e.float32_floor_max_abs:.2e}; "
                    f"float64 build {e.float64_lockstep_max_abs:.2e}"
                )
            if e.lockstep_floor_max_abs is not None:
                extra += f"; rounding floor {e.lockstep_floor_max_abs:.2e}"
            if e.float64_synced_max_abs is not None:
                extra += f"; float64 one step on from Python's {e.float64_synced_max_abs:.2e}"
            if self.arithmetic == "fixed":
                extra += f"; {e.lockstep_unequal_values} action value(s) not bit-identical"
            lines.append(
                f"  seed {e.seed}: lockstep max|Δa| {e.lockstep_max_abs:.2e}{extra} "
                f"({e.steps_python} steps)"
            )
            chaos = (
                " [chaotic: a Python run perturbed at rounding level differs too]"
                if e.chaotic
                else ""
            )
            lines.append(
                f"    closed loop: fitness python {e.fitness_python:.9g}, C {e.fitness_c:.9g} "
                f"(rel diff {e.fitness_rel_diff:.2e}; C ran {e.steps_c} steps, "
                f"{e.closed_loop_matched_steps} matching Python's){chaos}"
            )
            if e.nonfinite_obs:
                lines.append(f"    {e.nonfinite_obs} non-finite observation value(s) used as 0")
        ftol = self.fitness_rel_tol
        fit_tol = "exact" if ftol == 0 else f"tol {ftol:g}"
        tost = ""
        if self.closed_loop_tost_p is not None:
            tost = f", TOST p {self.closed_loop_tost_p:.3g}"
        lines.append(
            f"  lockstep {self.lockstep_max_abs:.2e} (tol {self.lockstep_tol:g}); closed-loop "
            f"fitness max rel diff {self.fitness_max_rel_diff:.2e} ({fit_tol}): "
            f"{self.closed_loop_verdict}{tost}"
        )
        lines += [f"  note: {n}" for n in self.notes]
        lines.append(self.memory.to_text())
        if not self.passed:
            lines.append("FAIL: " + "; ".join(self.failures))
        elif self.closed_loop_verdict == "inconclusive":  # say what the pass rests on
            lines.append("PASS (on the lockstep; the closed loop is inconclusive, see the note)")
        else:
            lines.append("PASS")
        return "\n".join(lines)


class _Lockstep:
    """Feeds each observation to every controller; drives the env with Python's action.

    ``c`` runs freely. float32 only: ``c_sync`` (float32) and ``c_exact`` (float64) get
    Python's state before each step, so ``|c_sync - c_exact|`` is C's own one-step
    rounding error and ``|py - c_exact|`` numpy's; ``ref`` is a free-running float64
    Python controller (the drift that float32 itself causes).
    """

    def __init__(
        self,
        py: Controller,
        c: CController,
        c_sync: CController | None = None,
        c_exact: CController | None = None,
        ref: Controller | None = None,
        c_ref: CController | None = None,
        alts: list[Controller] | None = None,
        c_sync64: CController | None = None,
    ) -> None:
        self.py, self.c, self.c_sync, self.c_exact, self.ref = py, c, c_sync, c_exact, ref
        self.c_sync64 = c_sync64  # float64 C set to the float64 Python's state each step
        self.c_ref = c_ref  # float64 C, free running beside ref: the semantics check
        self.alts = alts or []  # float64 Python, sums in other orders: the rounding floor
        self.n_in, self.n_out = py.n_in, py.n_out

    def reset(self) -> None:
        ctrls = (self.py, self.c, self.c_sync, self.c_exact, self.ref, self.c_ref, self.c_sync64)
        for ctrl in (*ctrls, *self.alts):
            if ctrl is not None:
                ctrl.reset()
        self.max_abs = self.sync_abs = self.numpy_abs = self.floor_abs = self.ref_abs = 0.0
        self.alt_abs = self.sync64_abs = 0.0
        self.synced = self.synced64 = False
        self.nonfinite = self.nonfinite_py = self.unequal = 0

    def step(self, obs: np.ndarray) -> np.ndarray:
        sync, exact_c = self.c_sync, self.c_exact
        state = None
        if sync is not None and exact_c is not None:
            state = python_plastic_state(self.py)
            if state is not None:
                sync.load_state(*state)
                exact_c.load_state(*state)
                self.synced = True
        py64 = self.py if self.ref is None else self.ref  # the float64 Python controller
        state64 = python_plastic_state(py64) if self.c_sync64 is not None else None
        a_sync64 = None
        if state64 is not None and self.c_sync64 is not None:
            # Its state: Python's at the previous step, advanced by one C step (so the C's
            # update is checked too, not only its forward pass); then Python's again.
            a_sync64 = self.c_sync64.step(obs)
            self.c_sync64.load_state(*state64)
            self.c_sync64.step(obs)
        a_py = self.py.step(obs)
        a_c = self.c.step(obs)
        self.max_abs = max(self.max_abs, max_abs_diff(a_py, a_c))
        self.unequal += int(np.count_nonzero(np.asarray(a_py) != np.asarray(a_c)))
        self.nonfinite += self.c.last_nonfinite
        self.nonfinite_py += int(np.sum(getattr(self.py, "last_nonfinite", 0)))
        if state is not None and sync is not None and exact_c is not None:
            exact = exact_c.step(obs)
            e_c = max_abs_diff(sync.step(obs), exact)
            e_np = max_abs_diff(a_py, exact)
            self.sync_abs = max(self.sync_abs, e_c)
            self.numpy_abs = max(self.numpy_abs, e_np)
        a_ref = a_py
        if self.ref is not None:
            a_ref = self.ref.step(obs)
            self.floor_abs = max(self.floor_abs, max_abs_diff(a_py, a_ref))
            if self.c_ref is not None:
                self.ref_abs = max(self.ref_abs, max_abs_diff(a_ref, self.c_ref.step(obs)))
        for alt in self.alts:  # float64, beside Python float64 (py, or ref for float32)
            self.alt_abs = max(self.alt_abs, max_abs_diff(a_ref, alt.step(obs)))
        if a_sync64 is not None:
            self.sync64_abs = max(self.sync64_abs, max_abs_diff(a_ref, a_sync64))
            self.synced64 = True
        return np.asarray(a_py, dtype=np.float64)


class _Perturbed:
    """A controller whose actions get ±delta (seeded signs): the chaos probe."""

    def __init__(self, ctrl: Controller, delta: float, seed: int) -> None:
        self.ctrl, self.delta, self.seed = ctrl, delta, seed
        self.n_in, self.n_out = ctrl.n_in, ctrl.n_out

    def reset(self) -> None:
        self.ctrl.reset()
        self.rng = np.random.default_rng(self.seed)

    def step(self, obs: np.ndarray) -> np.ndarray:
        a = np.asarray(self.ctrl.step(obs), dtype=np.float64)
        return a + self.delta * self.rng.choice((-1.0, 1.0), size=a.shape)


def verify(
    policy: Policy,
    task: Task | str | None = None,
    *,
    episodes: int = 1,
    dtype: str = "float64",
    seed: int = 0,
    max_steps: int | None = None,
    model: str | None = None,
    mw: int | None = None,
    name: str = "policy",
    arithmetic: str = "float",
    activation_dtype: str | None = None,
    progress: Progress | None = None,
) -> VerifyReport:
    """Check the C export of ``policy`` against its Python controller on ``task``.

    Args:
        policy: a :class:`wnchl.Policy` (converted first when ``model`` / ``mw`` given).
        task: a Task or preset name; default the policy's own task.
        episodes: episodes K, with env seeds ``seed, seed + 1, ...``.
        dtype: ``"float64"`` or ``"float32"`` (both the C export and the Python model);
            fixed arithmetic has a float32 interface and ignores it.
        max_steps: cap on episode length (default: the task's).
        arithmetic, activation_dtype: ``"fixed"`` checks the integer export (int8 / int16).
        progress: advanced by one per control step of the lockstep and the closed-loop
            run (``2 · episodes · max_steps`` in all; an episode that ends early jumps).

    Pass/fail (tolerances: :mod:`wnchl.checks.compare`): fixed point, every action
    bit-identical and every closed-loop fitness and step count equal; float64, lockstep
    within the larger of 1e-9 and 4x the measured rounding floor; float32, the synced
    one-step figure; float closed loop within ``FITNESS_REL`` unless chaotic, and chaotic
    episodes equivalent by TOST over the episodes (inconclusive with too few).
    """
    if episodes < 1:
        raise VerifyError(f"episodes must be >= 1, got {episodes}")
    fixed = arithmetic == "fixed"
    if fixed:
        dtype = "float32"
    if model is not None or mw is not None:
        to_cmodel(policy, name=name, dtype=dtype, model=model, mw=mw)  # same checks as export
        policy = policy.with_model(model or policy.model, mw=mw)
    task = task if task is not None else getattr(policy, "task", None)
    if task is None:
        raise VerifyError("no task given and the policy names none (use --task)")
    task_obj = make_task(task) if isinstance(task, str) else task
    if (task_obj.n_in, task_obj.n_out) != (policy.sizes[0], policy.sizes[-1]):
        raise VerifyError(
            f"policy sizes {'-'.join(map(str, policy.sizes))} do not fit task {task_obj.name} "
            f"({task_obj.n_in} observations, {task_obj.n_out} actions)"
        )
    cm = to_cmodel(
        policy, name=name, dtype=dtype, arithmetic=arithmetic, activation_dtype=activation_dtype
    )
    adt = cm.activation_dtype
    src = generate(cm)
    lib = load_library(cm, src)
    is32 = dtype == "float32" and not fixed
    exact = load_library(to_cmodel(policy, name=name, dtype="float64")) if is32 else None
    np_dtype = np.float32 if is32 else np.float64
    steps_cap = max_steps if max_steps is not None else task_obj.max_steps
    tol_fit = 0.0 if fixed else FITNESS_REL[dtype]
    assert tol_fit is not None

    def python_controller() -> Controller:
        if fixed:
            return policy.controller(arithmetic="fixed", activation_dtype=adt)
        return policy.controller(dtype=np_dtype)

    checks: list[EpisodeCheck] = []
    env = task_obj.make_env(seed)
    try:
        for e in range(episodes):
            s = seed + e
            lock = _Lockstep(
                python_controller(),
                lib.controller(),
                c_sync=lib.controller() if is32 else None,
                c_exact=exact.controller() if exact is not None else None,
                ref=policy.controller(dtype=np.float64) if is32 else None,
                c_ref=exact.controller() if exact is not None else None,
                alts=None if fixed else floor_controllers(policy, np.float64),
                c_sync64=None if fixed else (exact or lib).controller(),
            )
            r_py = run_episode(
                Ticking(lock, progress),
                env,
                task_obj.make_fitness(),
                seed=s,
                max_steps=steps_cap,
                record=True,
            )
            if progress is not None:
                progress.update(steps_cap - r_py.steps)
            c = lib.controller()
            r_c = run_episode(
                Ticking(c, progress),
                env,
                task_obj.make_fitness(),
                seed=s,
                max_steps=steps_cap,
                record=True,
            )
            if progress is not None:
                progress.update(steps_cap - r_c.steps)
            assert r_py.trajectory is not None and r_c.trajectory is not None  # record=True
            o_py, o_c = r_py.trajectory.observations, r_c.trajectory.observations
            t = min(len(o_py), len(o_c))
            same = np.all(np.abs(o_py[:t] - o_c[:t]) <= OBS_MATCH_ABS, axis=1)
            matched = int(t if same.all() else np.argmin(same))
            rel = rel_diff(r_c.fitness, r_py.fitness)
            chaotic = twin = None
            if not fixed and rel > tol_fit:
                delta = max(lock.max_abs if np.isfinite(lock.max_abs) else 0.0, 1e-15)
                probe = _Perturbed(policy.controller(dtype=np_dtype), delta, s)
                twin = run_episode(
                    probe, env, task_obj.make_fitness(), seed=s, max_steps=steps_cap
                ).fitness
                chaotic = rel_diff(twin, r_py.fitness) > tol_fit
            checks.append(
                EpisodeCheck(
                    seed=s,
                    steps_python=r_py.steps,
                    steps_c=r_c.steps,
                    fitness_python=r_py.fitness,
                    fitness_c=r_c.fitness,
                    fitness_rel_diff=rel,
                    lockstep_max_abs=lock.max_abs,
                    lockstep_synced_max_abs=lock.sync_abs if lock.synced else None,
                    numpy_synced_max_abs=lock.numpy_abs if lock.synced else None,
                    float32_floor_max_abs=lock.floor_abs if is32 else None,
                    float32_excess=(
                        one_step_excess(lock.sync_abs, lock.numpy_abs) if lock.synced else None
                    ),
                    float64_lockstep_max_abs=lock.ref_abs if is32 else None,
                    closed_loop_matched_steps=matched,
                    chaotic=chaotic,
                    fitness_perturbed_python=twin,
                    nonfinite_obs=lock.nonfinite,
                    lockstep_floor_max_abs=None if fixed else lock.alt_abs,
                    lockstep_unequal_values=lock.unequal,
                    nonfinite_obs_python=lock.nonfinite_py,
                    float64_synced_max_abs=lock.sync64_abs if lock.synced64 else None,
                )
            )
    finally:
        env.close()
    failures: list[str] = []
    notes: list[str] = []
    floor = None if fixed else max(_given(c.lockstep_floor_max_abs) for c in checks)
    if fixed:
        gated, tol_lock = _judge_fixed_lockstep(checks, failures)
    elif is32:
        gated, tol_lock = _judge_float32_lockstep(checks, _given(floor), failures, notes)
    else:
        tol_lock = max(ACTION_ABS["float64"], LOCKSTEP_FLOOR_FACTOR * _given(floor))
        gated = max(c.lockstep_max_abs for c in checks)
        if not gated <= tol_lock:
            one = _synced64(checks)
            if one is not None and one <= ACTION_ABS["float64"]:
                notes.append(_drift_note("lockstep", gated, tol_lock, one))
                gated, tol_lock = one, ACTION_ABS["float64"]
            else:
                failures.append(
                    f"lockstep max|Δa| {gated:.3e} > {tol_lock:.3g} (the larger of "
                    f"{ACTION_ABS['float64']:g} and {LOCKSTEP_FLOOR_FACTOR:g} x the rounding "
                    f"floor {floor:.3g}){_synced_clause(one)}"
                )
    verdict, tost_p = _judge_closed_loop(checks, tol_fit, fixed, failures, notes)
    return VerifyReport(
        task=task_obj.name,
        model=policy.model,
        dtype=dtype,
        mw=policy.mw,
        episodes=checks,
        lockstep_max_abs=gated,
        lockstep_tol=tol_lock,
        fitness_max_rel_diff=max(c.fitness_rel_diff for c in checks),
        fitness_rel_tol=tol_fit,
        passed=not failures,
        memory=memory_report(cm, src),
        failures=failures,
        notes=notes,
        arithmetic=arithmetic,
        activation_dtype=adt,
        lockstep_floor=floor,
        closed_loop_verdict=verdict,
        closed_loop_tost_p=tost_p,
    )


def _judge_fixed_lockstep(checks: list[EpisodeCheck], failures: list[str]) -> tuple[float, float]:
    gated = max(c.lockstep_max_abs for c in checks)
    unequal = sum(c.lockstep_unequal_values for c in checks)
    if unequal or not gated <= FIXED_ACTION_ABS:
        failures.append(
            f"lockstep: {unequal} action value(s) differ from Python's (max|Δa| {gated:.3e}); "
            "fixed point must be bit-identical"
        )
    bad = [c for c in checks if c.nonfinite_obs != c.nonfinite_obs_python]
    if bad:
        failures.append(
            f"non-finite observation counts differ (seed {bad[0].seed}: C {bad[0].nonfinite_obs}, "
            f"Python {bad[0].nonfinite_obs_python})"
        )
    return gated, FIXED_ACTION_ABS


def _judge_float32_lockstep(
    checks: list[EpisodeCheck], floor64: float, failures: list[str], notes: list[str]
) -> tuple[float, float]:
    tol_lock = ACTION_ABS["float32"]
    if not all(c.float32_excess is not None for c in checks):
        gated = max(c.lockstep_max_abs for c in checks)
        if not gated <= tol_lock:
            failures.append(f"lockstep max|Δa| {gated:.3e} > {tol_lock:g}")
        return gated, tol_lock
    gated = max(_given(c.lockstep_synced_max_abs) for c in checks)
    worst = max(checks, key=lambda c: _given(c.float32_excess))
    if not _given(worst.float32_excess) <= 0:
        failures.append(
            f"lockstep one-step error {worst.lockstep_synced_max_abs:.3e} > {tol_lock:g} "
            f"and > {FLOAT32_NUMPY_FACTOR:g} x numpy's own float32 error "
            f"{worst.numpy_synced_max_abs:.3e}"
        )
    elif gated > tol_lock:
        notes.append(
            f"one-step error {gated:.2e} > {tol_lock:g} but within {FLOAT32_NUMPY_FACTOR:g} x "
            f"numpy float32's own ({max(_given(c.numpy_synced_max_abs) for c in checks):.2e}): "
            "large state"
        )
    sem = max(_given(c.float64_lockstep_max_abs) for c in checks)
    tol64 = max(ACTION_ABS["float64"], LOCKSTEP_FLOOR_FACTOR * floor64)
    if not sem <= tol64:
        one = _synced64(checks)
        if one is not None and one <= ACTION_ABS["float64"]:
            notes.append(_drift_note("float64 build", sem, tol64, one))
        else:
            failures.append(
                f"float64 build of the same export: lockstep {sem:.3e} > {tol64:.3g} "
                f"(rounding floor {floor64:.3g}){_synced_clause(one)}"
            )
    return gated, tol_lock


def _synced64(checks: list[EpisodeCheck]) -> float | None:
    """The largest float64 one-step error from Python's state, if every episode has it."""
    if not all(c.float64_synced_max_abs is not None for c in checks):
        return None
    return max(_given(c.float64_synced_max_abs) for c in checks)


def _synced_clause(one: float | None) -> str:
    return "" if one is None else f"; one step on from Python's state: {one:.3e}"


def _drift_note(what: str, drift: float, tol: float, one: float) -> str:
    return (
        f"{what}: free-running drift {drift:.2e} > {tol:.3g}, but one step on from "
        f"Python's state (an update and a forward pass) agrees to {one:.2e} "
        f"(<= {ACTION_ABS['float64']:g}): the policy's weights amplify rounding differences"
    )


def _judge_closed_loop(
    checks: Sequence[Any],
    tol_fit: float,
    fixed: bool,
    failures: list[str],
    notes: list[str],
) -> tuple[str, float | None]:
    """The closed-loop verdict: exact (fixed), within tolerance, equivalent (TOST over the
    episodes, when some are chaotic), inconclusive (too few episodes for TOST), failed.

    ``checks``: per-episode records with ``seed``, ``fitness_c``, ``fitness_python``,
    ``steps_c``, ``steps_python``, ``fitness_rel_diff`` and ``chaotic`` (host
    :class:`EpisodeCheck` or target episodes alike)."""
    if fixed:
        bad = [c for c in checks if c.fitness_c != c.fitness_python or c.steps_c != c.steps_python]
        if bad:
            b = bad[0]
            failures.append(
                f"closed loop (seed {b.seed}): C fitness {b.fitness_c!r} in {b.steps_c} steps, "
                f"Python {b.fitness_python!r} in {b.steps_python}; fixed point must match exactly"
            )
            return "failed", None
        return "exact", None
    bad = [c for c in checks if c.fitness_rel_diff > tol_fit and not c.chaotic]
    if bad:
        failures.append(
            f"closed-loop fitness rel diff {max(c.fitness_rel_diff for c in bad):.3e} > "
            f"{tol_fit:g} (seed {bad[0].seed}; not explained by chaos)"
        )
        return "failed", None
    chaotic = [c.seed for c in checks if c.chaotic]
    if not chaotic:
        return "within tolerance", None
    n = len(checks)
    if n < CLOSED_LOOP_MIN_EPISODES:
        notes.append(
            f"seed(s) {chaotic}: the simulator amplifies rounding-level action differences (a "
            "Python run perturbed by the lockstep deviation diverges too); their fitness is "
            f"judged by a TOST equivalence test over >= {CLOSED_LOOP_MIN_EPISODES} episodes, "
            f"so with {n} the closed loop is inconclusive (run --episodes "
            f"{CLOSED_LOOP_MIN_EPISODES}, or verify a fixed-point export: it must match exactly)"
        )
        return "inconclusive", None
    from wnchl.experiments.stats import tost

    f_c = np.array([c.fitness_c for c in checks])
    f_py = np.array([c.fitness_python for c in checks])
    spread = float(np.concatenate([f_c, f_py]).std(ddof=1))
    if spread == 0.0:
        p = 0.0 if np.array_equal(f_c, f_py) else 1.0
    else:
        p = tost(f_c, f_py, CLOSED_LOOP_EQUIV_STD * spread).pvalue
    if not p < CLOSED_LOOP_ALPHA:
        failures.append(
            f"closed loop: C's fitness over {n} episodes is not shown equivalent to Python's "
            f"(TOST p {p:.3g} >= {CLOSED_LOOP_ALPHA:g}, bound {CLOSED_LOOP_EQUIV_STD:g} std = "
            f"{CLOSED_LOOP_EQUIV_STD * spread:.3g}; mean C {f_c.mean():.4g}, "
            f"Python {f_py.mean():.4g})"
        )
        return "failed", p
    notes.append(
        f"seed(s) {chaotic} chaotic: C's fitness over the {n} episodes is equivalent to "
        f"Python's by TOST (p {p:.3g} < {CLOSED_LOOP_ALPHA:g}, bound "
        f"{CLOSED_LOOP_EQUIV_STD:g} std of the fitness)"
    )
    return "equivalent", p
