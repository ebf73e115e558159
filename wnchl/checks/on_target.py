"""Check an export on an emulated chip, replayed or live in the simulator loop.

- *Replay* (:func:`verify_on_target`): :func:`record_observations` records one real
  simulator episode (pybullet / pymunk, the policy in Python); the firmware replays the
  observations on the target (:mod:`wnchl.targets.emulate`) and its actions are compared
  with the Python model of the same precision, format and arithmetic fed the same
  observations. Also: the fraction of action values bit-equal to the same replay built
  for the host, the cost per step and the stack.
- *Live* (:func:`verify_live`): the firmware runs on the emulator *inside* the episode
  loop (:class:`wnchl.targets.live.LiveController`): each observation of the simulator
  goes to the emulated chip and its actions drive the simulator. Every action is also
  compared with Python's on the same observation, and the closed-loop fitness and step
  count with a pure-Python episode: fixed point must match exactly; float exports are
  judged like host closed loops (:mod:`wnchl.checks.verify`).

Tolerances: :mod:`wnchl.checks.compare`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.checks.compare import (
    FITNESS_REL,
    bit_equal_fraction,
    compare_actions,
    max_abs_diff,
    rel_diff,
)
from wnchl.export import to_cmodel
from wnchl.targets import Target, TargetError, TargetSize, get_target, measure, run_on_target
from wnchl.tasks.base import Task, make_task
from wnchl.tasks.runner import Controller, rollout, run_episode

if TYPE_CHECKING:
    from wnchl.policy import Policy


def _controller(policy: Policy, dtype: str, activation_dtype: str, arithmetic: str) -> Controller:
    if arithmetic == "fixed":
        return policy.controller(arithmetic="fixed", activation_dtype=activation_dtype)
    return policy.controller(np.dtype(dtype), activation_dtype=activation_dtype)


def record_episode(
    policy: Policy,
    task: Task | str,
    *,
    steps: int = 200,
    seed: int = 0,
    activation_dtype: str = "float",
    arithmetic: str = "float",
) -> tuple[np.ndarray, float, int]:
    """(observations (T, n_0), fitness, steps) of one episode driven by ``policy`` (Python)."""
    task_obj = make_task(task) if isinstance(task, str) else task
    dtype = "float32" if arithmetic == "fixed" else "float64"
    ctrl = _controller(policy, dtype, activation_dtype, arithmetic)
    out = rollout(ctrl, task_obj, seed=seed, record=True, max_steps=steps)
    assert isinstance(out, tuple) and out[1].trajectory is not None  # record=True
    obs = np.asarray(out[1].trajectory.observations, dtype=np.float64)[:steps]
    if len(obs) == 0:
        raise TargetError("the recorded episode has no observations")
    return obs, float(out[0]), int(out[1].steps)


def record_observations(
    policy: Policy,
    task: Task | str,
    *,
    steps: int = 200,
    seed: int = 0,
    activation_dtype: str = "float",
    arithmetic: str = "float",
) -> np.ndarray:
    """(T, n_0) observations of one simulator episode driven by ``policy`` (Python)."""
    return record_episode(
        policy,
        task,
        steps=steps,
        seed=seed,
        activation_dtype=activation_dtype,
        arithmetic=arithmetic,
    )[0]


@dataclass
class TargetEpisode:
    """One episode on the target: replayed (``fitness_c`` None) or live (closed loop)."""

    seed: int
    steps_python: int
    steps_c: int
    fitness_python: float | None
    fitness_c: float | None
    max_abs_vs_python: float
    equal_fraction_vs_python: float
    cost_median: float | None
    cost_max: float | None
    nonfinite_obs: int = 0
    fitness_rel_diff: float = 0.0
    chaotic: bool | None = None


@dataclass
class TargetCheck:
    """One replay or live run on a target judged against Python (and the host build)."""

    target: str
    model: str
    dtype: str
    activation_dtype: str
    steps: int
    max_abs_vs_python: float
    equal_fraction_vs_python: float
    float32_floor: float | None
    tolerance: str
    bits_equal_host: float | None  # fraction of action values bit-equal to the host build
    cost_median: float | None
    cost_max: float | None
    cost_unit: str | None
    clock_hz: int | None
    stack_used: int | None
    size: TargetSize | None
    passed: bool
    failures: list[str] = field(default_factory=list)
    arithmetic: str = "float"
    mode: str = "replay"  # "replay" (a recorded episode) or "live" (in the simulator loop)
    episodes: list[TargetEpisode] = field(default_factory=list)
    closed_loop_verdict: str | None = None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["size"] = self.size.as_dict() if self.size else None
        return d

    def to_text(self) -> str:
        how = (
            f"integer fixed point, {self.activation_dtype}"
            if self.arithmetic == "fixed"
            else (f"{self.dtype}, activations {self.activation_dtype}")
        )
        what = (
            f"{len(self.episodes)} live episode(s), {self.steps} steps in the simulator loop"
            if self.mode == "live"
            else f"{self.steps} recorded steps"
        )
        lines = [
            f"verify on {self.target}: {self.model} {how}, {what}",
            f"  vs Python: max|Δa| {self.max_abs_vs_python:.3e}, "
            f"{100 * self.equal_fraction_vs_python:.1f}% of action values equal "
            f"(tolerance: {self.tolerance})",
        ]
        if self.mode == "live":
            for e in self.episodes:
                lines.append(
                    f"  seed {e.seed}: closed loop on the emulated chip: fitness "
                    f"{e.fitness_c:.9g} in {e.steps_c} steps, Python {e.fitness_python:.9g} in "
                    f"{e.steps_python}" + (" [chaotic]" if e.chaotic else "")
                )
            if self.closed_loop_verdict:
                lines.append(f"  closed-loop fitness: {self.closed_loop_verdict}")
        if self.bits_equal_host is not None:
            lines.append(
                f"  vs host C build: {100 * self.bits_equal_host:.1f}% of action values bit-equal"
            )
        if self.cost_median is not None and self.cost_max is not None:
            line = (
                f"  cost per step: median {self.cost_median:.0f} {self.cost_unit}, "
                f"max {self.cost_max:.0f}"
            )
            if self.cost_unit == "cycles" and self.clock_hz:
                line += (
                    f" = {1e3 * self.cost_max / self.clock_hz:.2f} ms at "
                    f"{self.clock_hz / 1e6:g} MHz"
                )
            lines.append(line)
        if self.stack_used is not None:
            lines.append(f"  stack high-water (painted): {self.stack_used} B")
        lines += [f"  note: {n}" for n in self.notes]
        if self.size is not None:
            lines.append(self.size.to_text())
        lines.append("PASS" if self.passed else "FAIL: " + "; ".join(self.failures))
        return "\n".join(lines)


def python_actions(
    policy: Policy,
    observations: np.ndarray,
    dtype: str,
    activation_dtype: str = "float",
    arithmetic: str = "float",
) -> np.ndarray:
    """The Python controller's actions over ``observations`` (same precision and format)."""
    ctrl = _controller(policy, dtype, activation_dtype, arithmetic)
    ctrl.reset()
    return np.array([ctrl.step(np.asarray(o, dtype=np.dtype(dtype))) for o in observations])


def _size_failures(size: TargetSize | None, stack_used: int | None, target: Target) -> list[str]:
    fails = []
    if size is not None and not size.fits:
        fails.append(size.to_text().splitlines()[2].strip())
    if (
        stack_used is not None
        and size is not None
        and target.family == "avr"
        and stack_used > size.stack_estimate
    ):
        fails.append(f"painted stack {stack_used} B > estimate {size.stack_estimate} B")
    return fails


def verify_on_target(
    policy: Policy,
    target: Target | str,
    *,
    observations: np.ndarray,
    name: str = "policy",
    dtype: str = "float32",
    activation_dtype: str | None = None,
    model: str | None = None,
    mw: int | None = None,
    host_reference: bool = True,
    with_size: bool = True,
    rec_source: str = "",
    arithmetic: str = "float",
    seed: int = 0,
    fitness_python: float | None = None,
    steps_python: int | None = None,
) -> TargetCheck:
    """Replay ``observations`` through the export of ``policy`` on ``target`` and judge it."""
    target = get_target(target) if isinstance(target, str) else target
    if model is not None or mw is not None:
        policy = policy.with_model(model or policy.model, mw=mw)
    cm = to_cmodel(
        policy, name=name, dtype=dtype, activation_dtype=activation_dtype, arithmetic=arithmetic
    )
    adt = cm.activation_dtype
    run = run_on_target(cm, target, observations, rec_source=rec_source)
    want = python_actions(policy, observations, dtype, adt, arithmetic)
    floor = None
    if dtype == "float32" and adt == "float" and arithmetic == "float":
        ref = python_actions(policy, observations, "float64")
        floor = max_abs_diff(want, ref)
    cmp = compare_actions(
        run.actions, want, dtype=dtype, activation_dtype=adt, floor=floor, arithmetic=arithmetic
    )
    fails = list(cmp.failures)
    host_eq = None
    if host_reference and target.family != "host":
        host = run_on_target(cm, "host", observations, rec_source=rec_source)
        host_eq = bit_equal_fraction(host.actions, run.actions)
    size = measure(cm, target) if with_size else None
    fails += _size_failures(size, run.stack_used, target)
    episode = TargetEpisode(
        seed=seed,
        steps_python=steps_python if steps_python is not None else run.steps,
        steps_c=run.steps,
        fitness_python=fitness_python,
        fitness_c=None,
        max_abs_vs_python=cmp.max_abs,
        equal_fraction_vs_python=cmp.equal_fraction,
        cost_median=run.cost_median,
        cost_max=run.cost_max,
        nonfinite_obs=run.nonfinite_steps,
    )
    return TargetCheck(
        target=target.name,
        model=policy.model,
        dtype=dtype,
        activation_dtype=adt,
        steps=run.steps,
        max_abs_vs_python=cmp.max_abs,
        equal_fraction_vs_python=cmp.equal_fraction,
        float32_floor=floor,
        tolerance=cmp.tolerance,
        bits_equal_host=host_eq,
        cost_median=run.cost_median,
        cost_max=run.cost_max,
        cost_unit=run.cost_unit,
        clock_hz=target.clock_hz,
        stack_used=run.stack_used,
        size=size,
        passed=not fails,
        failures=fails,
        arithmetic=arithmetic,
        mode="replay",
        episodes=[episode],
    )


class _Beside:
    """Drives the simulator with ``chip`` while a Python controller sees the same
    observations: their actions are compared step by step."""

    def __init__(self, chip: Controller, py: Controller, ref: Controller | None) -> None:
        self.chip, self.py, self.ref = chip, py, ref
        self.n_in, self.n_out = chip.n_in, chip.n_out

    def reset(self) -> None:
        for c in (self.chip, self.py, self.ref):
            if c is not None:
                c.reset()
        self.got: list[np.ndarray] = []
        self.want: list[np.ndarray] = []
        self.floor = 0.0

    def step(self, obs: np.ndarray) -> np.ndarray:
        a = self.chip.step(obs)
        w = self.py.step(obs)
        self.got.append(np.asarray(a))
        self.want.append(np.asarray(w))
        if self.ref is not None:
            self.floor = max(self.floor, max_abs_diff(w, self.ref.step(obs)))
        return np.asarray(a, dtype=np.float64)


def verify_live(
    policy: Policy,
    target: Target | str,
    task: Task | str,
    *,
    episodes: int = 1,
    seed: int = 0,
    max_steps: int | None = None,
    name: str = "policy",
    dtype: str = "float32",
    activation_dtype: str | None = None,
    arithmetic: str = "float",
    with_size: bool = True,
) -> TargetCheck:
    """Run ``episodes`` closed-loop episodes with the firmware on ``target``'s emulator
    driving the simulator, and judge them against Python."""
    from wnchl.checks.verify import _judge_closed_loop, _Perturbed
    from wnchl.targets.live import LiveController

    target = get_target(target) if isinstance(target, str) else target
    task_obj = make_task(task) if isinstance(task, str) else task
    fixed = arithmetic == "fixed"
    cm = to_cmodel(
        policy, name=name, dtype=dtype, activation_dtype=activation_dtype, arithmetic=arithmetic
    )
    adt = cm.activation_dtype
    cap = max_steps if max_steps is not None else task_obj.max_steps
    float_ref = dtype == "float32" and adt == "float" and not fixed
    tol_fit = 0.0 if fixed else FITNESS_REL[dtype]
    assert tol_fit is not None
    rows: list[TargetEpisode] = []
    got_all, want_all, costs, floors = [], [], [], []
    env = task_obj.make_env(seed)
    try:
        with LiveController(cm, target) as chip:
            for e in range(episodes):
                s = seed + e
                beside = _Beside(
                    chip,
                    _controller(policy, dtype, adt, arithmetic),
                    policy.controller(np.float64) if float_ref else None,
                )
                r_c = run_episode(beside, env, task_obj.make_fitness(), seed=s, max_steps=cap)
                r_py = run_episode(
                    _controller(policy, dtype, adt, arithmetic),
                    env,
                    task_obj.make_fitness(),
                    seed=s,
                    max_steps=cap,
                )
                got, want = np.array(beside.got), np.array(beside.want)
                cmp = compare_actions(
                    got, want, dtype=dtype, activation_dtype=adt, arithmetic=arithmetic
                )
                c = np.array(chip.costs) if chip.costs else None
                rel = rel_diff(r_c.fitness, r_py.fitness)
                chaotic = None
                if not fixed and rel > tol_fit:  # the chaos probe of wnchl.checks.verify
                    delta = max(cmp.max_abs if np.isfinite(cmp.max_abs) else 0.0, 1e-15)
                    probe = _Perturbed(_controller(policy, dtype, adt, arithmetic), delta, s)
                    twin = run_episode(
                        probe, env, task_obj.make_fitness(), seed=s, max_steps=cap
                    ).fitness
                    chaotic = rel_diff(twin, r_py.fitness) > tol_fit
                rows.append(
                    TargetEpisode(
                        seed=s,
                        steps_python=r_py.steps,
                        steps_c=r_c.steps,
                        fitness_python=r_py.fitness,
                        fitness_c=r_c.fitness,
                        max_abs_vs_python=cmp.max_abs,
                        equal_fraction_vs_python=cmp.equal_fraction,
                        cost_median=None if c is None else float(np.median(c)),
                        cost_max=None if c is None else float(np.max(c)),
                        nonfinite_obs=chip.nonfinite_total,
                        fitness_rel_diff=rel,
                        chaotic=chaotic,
                    )
                )
                got_all.append(got)
                want_all.append(want)
                floors.append(beside.floor)
                if c is not None:
                    costs.append(c)
    finally:
        env.close()
    floor = max(floors) if float_ref else None
    cmp = compare_actions(
        np.concatenate(got_all),
        np.concatenate(want_all),
        dtype=dtype,
        activation_dtype=adt,
        floor=floor,
        arithmetic=arithmetic,
    )
    fails = list(cmp.failures)
    notes: list[str] = []
    verdict, _ = _judge_closed_loop(rows, tol_fit, fixed, fails, notes)
    size = measure(cm, target) if with_size and target.family != "host" else None
    fails += _size_failures(size, None, target)
    allc = np.concatenate(costs) if costs else None
    return TargetCheck(
        target=target.name,
        model=policy.model,
        dtype=dtype,
        activation_dtype=adt,
        steps=int(sum(r.steps_c for r in rows)),
        max_abs_vs_python=cmp.max_abs,
        equal_fraction_vs_python=cmp.equal_fraction,
        float32_floor=floor,
        tolerance=cmp.tolerance,
        bits_equal_host=None,
        cost_median=None if allc is None else float(np.median(allc)),
        cost_max=None if allc is None else float(np.max(allc)),
        cost_unit=target.cost_unit,
        clock_hz=target.clock_hz,
        stack_used=None,
        size=size,
        passed=not fails,
        failures=fails,
        arithmetic=arithmetic,
        mode="live",
        episodes=rows,
        closed_loop_verdict=verdict,
        notes=notes,
    )
