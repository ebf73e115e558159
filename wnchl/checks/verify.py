"""Host checks that the exported C does what the Python controller does, on a task.

:func:`verify` runs a policy's Python and C controllers on a task: *lockstep* (one
observation stream, produced by the Python controller, fed to both; max |Δaction|)
and *closed loop* (the C controller alone drives the simulator; fitness vs Python).
The C runs through the cffi bridge (:mod:`wnchl.cbridge`); the tolerances and why they
are what they are: :mod:`wnchl.checks.compare`.

A closed-loop fitness difference over the tolerance is *chaotic*, not a failure, when a
Python run with its actions perturbed at the lockstep deviation also diverges: no two
implementations that round differently could then agree (seen on the Ant: a 1e-15
action perturbation changes a 200-step fitness from 1.2 to 28).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.cbridge import CController, load_library
from wnchl.checks.compare import (
    ACTION_ABS,
    FITNESS_REL,
    OBS_MATCH_ABS,
    max_abs_diff,
    one_step_excess,
    rel_diff,
)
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
    step (numpy's). A step passes when C's error is <= 1e-4, or no larger than
    numpy's own (large plastic weights make |z| large, and float32 rounding of z
    grows with it: no float32 code can then reach 1e-4). float32_floor_max_abs:
    Python float32 vs Python float64, free running: the drift float32 itself causes.
    float32_excess: max over steps of C's error minus its allowance (<= 0 passes).
    float64_lockstep_max_abs (float32 only): the same export in float64 vs Python
    float64, free running, gated at 1e-9: the float32 check alone compares C with C,
    so this pins the semantics.
    closed_loop_matched_steps: closed-loop steps whose observation equals Python's
    closed-loop observation to 1e-6 (a chaotic simulator diverges after some steps).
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

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["memory"] = self.memory.as_dict()
        return d

    def to_text(self) -> str:
        lines = [
            f"verify: {self.model}{f' M_w={self.mw}' if self.mw else ''} {self.dtype} "
            f"on {self.task}, {len(self.episodes)} episode(s)"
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
        fit_tol = "reported only" if ftol is None else f"tol {ftol:g}"
        lines.append(
            f"  lockstep {self.lockstep_max_abs:.2e} (tol {self.lockstep_tol:g}); closed-loop "
            f"fitness max rel diff {self.fitness_max_rel_diff:.2e} ({fit_tol})"
        )
        lines += [f"  note: {n}" for n in self.notes]
        lines.append(self.memory.to_text())
        lines.append("PASS" if self.passed else "FAIL: " + "; ".join(self.failures))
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
    ) -> None:
        self.py, self.c, self.c_sync, self.c_exact, self.ref = py, c, c_sync, c_exact, ref
        self.c_ref = c_ref  # float64 C, free running beside ref: the semantics check
        self.n_in, self.n_out = py.n_in, py.n_out

    def reset(self) -> None:
        for ctrl in (self.py, self.c, self.c_sync, self.c_exact, self.ref, self.c_ref):
            if ctrl is not None:
                ctrl.reset()
        self.max_abs = self.sync_abs = self.numpy_abs = self.floor_abs = self.ref_abs = 0.0
        self.excess = -np.inf  # max over steps of C's error minus its allowance
        self.synced = False
        self.nonfinite = 0

    def step(self, obs: np.ndarray) -> np.ndarray:
        sync, exact_c = self.c_sync, self.c_exact
        state = None
        if sync is not None and exact_c is not None:
            state = python_plastic_state(self.py)
            if state is not None:
                sync.load_state(*state)
                exact_c.load_state(*state)
                self.synced = True
        a_py = self.py.step(obs)
        self.max_abs = max(self.max_abs, max_abs_diff(a_py, self.c.step(obs)))
        self.nonfinite += self.c.last_nonfinite
        if state is not None and sync is not None and exact_c is not None:
            exact = exact_c.step(obs)
            e_c = max_abs_diff(sync.step(obs), exact)
            e_np = max_abs_diff(a_py, exact)
            self.sync_abs = max(self.sync_abs, e_c)
            self.numpy_abs = max(self.numpy_abs, e_np)
            self.excess = max(self.excess, one_step_excess(e_c, e_np))
        if self.ref is not None:
            a_ref = self.ref.step(obs)
            self.floor_abs = max(self.floor_abs, max_abs_diff(a_py, a_ref))
            if self.c_ref is not None:
                self.ref_abs = max(self.ref_abs, max_abs_diff(a_ref, self.c_ref.step(obs)))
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
    progress: Progress | None = None,
) -> VerifyReport:
    """Check the C export of ``policy`` against its Python controller on ``task``.

    Args:
        policy: a :class:`wnchl.Policy` (converted first when ``model`` / ``mw`` given).
        task: a Task or preset name; default the policy's own task.
        episodes: episodes K, with env seeds ``seed, seed + 1, ...``.
        dtype: ``"float64"`` or ``"float32"`` (both the C export and the Python model).
        max_steps: cap on episode length (default: the task's).
        progress: advanced by one per control step of the lockstep and the closed-loop
            run (``2 · episodes · max_steps`` in all; an episode that ends early jumps).

    Pass/fail: lockstep within ``ACTION_ABS`` (float32: the synced one-step figure);
    float64 closed-loop fitness within 1e-6 relative unless the episode is chaotic
    (see :class:`EpisodeCheck`), which is reported as a note instead.
    """
    if episodes < 1:
        raise VerifyError(f"episodes must be >= 1, got {episodes}")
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
    cm = to_cmodel(policy, name=name, dtype=dtype)
    src = generate(cm)
    lib = load_library(cm, src)
    is32 = dtype == "float32"
    exact = load_library(to_cmodel(policy, name=name, dtype="float64")) if is32 else None
    np_dtype = np.float32 if is32 else np.float64
    steps_cap = max_steps if max_steps is not None else task_obj.max_steps
    tol_lock, tol_fit = ACTION_ABS[dtype], FITNESS_REL[dtype]
    checks: list[EpisodeCheck] = []
    env = task_obj.make_env(seed)
    try:
        for e in range(episodes):
            s = seed + e
            lock = _Lockstep(
                policy.controller(dtype=np_dtype),
                lib.controller(),
                c_sync=lib.controller() if is32 else None,
                c_exact=exact.controller() if exact is not None else None,
                ref=policy.controller(dtype=np.float64) if is32 else None,
                c_ref=exact.controller() if exact is not None else None,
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
            if tol_fit is not None and rel > tol_fit:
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
                    float32_excess=float(lock.excess) if lock.synced else None,
                    float64_lockstep_max_abs=lock.ref_abs if is32 else None,
                    closed_loop_matched_steps=matched,
                    chaotic=chaotic,
                    fitness_perturbed_python=twin,
                    nonfinite_obs=lock.nonfinite,
                )
            )
    finally:
        env.close()
    rel_max = max(c.fitness_rel_diff for c in checks)
    failures, notes = [], []
    if is32 and all(c.float32_excess is not None for c in checks):
        gated = max(_given(c.lockstep_synced_max_abs) for c in checks)
        worst = max(checks, key=lambda c: _given(c.float32_excess))
        if not _given(worst.float32_excess) <= 0:
            failures.append(
                f"lockstep one-step error {worst.lockstep_synced_max_abs:.3e} > {tol_lock:g} "
                f"and > numpy's own float32 error {worst.numpy_synced_max_abs:.3e}"
            )
        elif gated > tol_lock:
            notes.append(
                f"one-step error {gated:.2e} > {tol_lock:g} but within numpy float32's "
                f"own ({max(_given(c.numpy_synced_max_abs) for c in checks):.2e}): large state"
            )
        sem = max(_given(c.float64_lockstep_max_abs) for c in checks)
        if not sem <= ACTION_ABS["float64"]:
            failures.append(
                f"float64 build of the same export: lockstep {sem:.3e} > {ACTION_ABS['float64']:g}"
            )
    else:  # float64, or a Python controller that does not expose its state
        gated = max(c.lockstep_max_abs for c in checks)
        if not gated <= tol_lock:
            failures.append(f"lockstep max|Δa| {gated:.3e} > {tol_lock:g}")
    if tol_fit is not None:
        bad = [c for c in checks if c.fitness_rel_diff > tol_fit and not c.chaotic]
        if bad:
            failures.append(
                f"closed-loop fitness rel diff {max(c.fitness_rel_diff for c in bad):.3e} > "
                f"{tol_fit:g} (seed {bad[0].seed}; not explained by chaos)"
            )
    chaotic_seeds = [c.seed for c in checks if c.chaotic]
    if chaotic_seeds:
        notes.append(
            f"seed(s) {chaotic_seeds}: the simulator amplifies rounding-level action differences "
            "(a Python run perturbed by the lockstep deviation diverges too), so their "
            "closed-loop fitness is reported, not judged"
        )
    return VerifyReport(
        task=task_obj.name,
        model=policy.model,
        dtype=dtype,
        mw=policy.mw,
        episodes=checks,
        lockstep_max_abs=gated,
        lockstep_tol=tol_lock,
        fitness_max_rel_diff=rel_max,
        fitness_rel_tol=tol_fit,
        passed=not failures,
        memory=memory_report(cm, src),
        failures=failures,
        notes=notes,
    )
