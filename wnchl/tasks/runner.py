"""The episode loop shared by every task: run a controller, score it, record it.

``rollout`` is the convenience entry point (policy or controller + task name or
object). ``run_episode`` is the loop itself, for callers that keep one env per
worker and reuse it across episodes. ``run_population`` steps P envs in
lockstep with one population-batched controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, overload

import numpy as np

from wnchl.tasks.base import Env, Fitness, Task, make_task


class Controller(Protocol):
    """What the runner needs of a controller (Python models and the cffi C bridge alike).

    After ``step``, ``activations`` holds every layer's post-activations
    (layer 0 = φ(obs)) and ``preactivations`` every non-input layer's
    pre-activations (index 0 is None), for trajectory recording.
    """

    n_in: int
    n_out: int

    def reset(self) -> None: ...

    def step(self, obs: np.ndarray) -> np.ndarray: ...


class ControllerSource(Protocol):
    """Anything that builds a fresh controller: a policy, a deployment, a compiled C library."""

    def controller(self) -> Controller: ...


def as_controller(agent: ControllerSource | Controller) -> Controller:
    """``agent.controller()`` for a policy (anything with ``.controller()``), else ``agent``."""
    return agent.controller() if hasattr(agent, "controller") else agent


@dataclass
class Trajectory:
    """Per-step record of an episode: arrays with one row per control step."""

    observations: np.ndarray  # (T, n_0) raw observations fed to the controller
    actions: np.ndarray  # (T, n_L)
    activations: list[np.ndarray]  # per layer, (T, n_l); layer 0 = φ(obs)
    preactivations: list[np.ndarray | None]  # per layer, (T, n_l); None for layer 0
    rewards: np.ndarray  # (T,)
    infos: list[dict] = field(default_factory=list)


@dataclass
class EpisodeResult:
    fitness: float
    steps: int
    terminated: bool
    truncated: bool
    early_stopped: bool
    extras: dict[str, float]
    trajectory: Trajectory | None = None


class _Recorder:
    def __init__(self) -> None:
        self.obs: list[np.ndarray] = []
        self.act: list[np.ndarray] = []
        self.rew: list[float] = []
        self.acts: list[list[np.ndarray]] = []
        self.pre: list[list[np.ndarray | None]] = []
        self.infos: list[dict] = []

    def add(self, ctrl: Controller, obs: np.ndarray, action: np.ndarray) -> None:
        self.obs.append(np.array(obs, dtype=np.float64, copy=True))
        self.act.append(np.array(action, dtype=np.float64, copy=True))
        acts = getattr(ctrl, "activations", None)
        pre = getattr(ctrl, "preactivations", None)
        if acts is not None:
            self.acts.append([np.array(a, dtype=np.float64) for a in acts])
        if pre is not None:
            self.pre.append([None if p is None else np.array(p, dtype=np.float64) for p in pre])

    def finish(self) -> Trajectory:
        n_layers = len(self.acts[0]) if self.acts else 0
        activations = [np.stack([s[l] for s in self.acts]) for l in range(n_layers)]
        preactivations: list[np.ndarray | None] = []
        if self.pre:
            for l in range(len(self.pre[0])):
                preactivations.append(
                    None if self.pre[0][l] is None else np.stack([s[l] for s in self.pre])  # type: ignore[misc]
                )
        return Trajectory(
            observations=np.stack(self.obs) if self.obs else np.zeros((0, 0)),
            actions=np.stack(self.act) if self.act else np.zeros((0, 0)),
            activations=activations,
            preactivations=preactivations,
            rewards=np.asarray(self.rew, dtype=np.float64),
            infos=self.infos,
        )


def run_episode(
    controller: Controller,
    env: Env,
    fitness: Fitness,
    *,
    seed: int | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
    record: bool = False,
    record_infos: bool = False,
) -> EpisodeResult:
    """Run one episode of ``controller`` in ``env`` and score it with ``fitness``.

    The controller is reset first. The episode ends when the env terminates or
    truncates, when ``fitness.update`` asks for an early stop, or after
    ``max_steps`` control steps.
    """
    controller.reset()
    obs, info = env.reset(seed=seed, options=options)
    fitness.start(info)
    rec = _Recorder() if record else None
    steps = 0
    terminated = truncated = early = False
    limit = max_steps if max_steps is not None else 10**12
    while steps < limit:
        action = controller.step(obs)
        if rec is not None:
            rec.add(controller, obs, action)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        early = fitness.update(reward, info)
        if rec is not None:
            rec.rew.append(float(reward))
            if record_infos:
                rec.infos.append(dict(info))
        if terminated or truncated or early:
            break
    return EpisodeResult(
        fitness=float(fitness.value),
        steps=steps,
        terminated=bool(terminated),
        truncated=bool(truncated),
        early_stopped=bool(early),
        extras=fitness.extras(),
        trajectory=rec.finish() if rec is not None else None,
    )


def run_population(
    controller: Controller,
    envs: list[Env],
    fitnesses: list[Fitness],
    *,
    seeds: list[int | None],
    max_steps: int | None = None,
) -> list[EpisodeResult]:
    """Run P episodes in lockstep with one population-batched controller.

    ``controller.step`` takes a (P, n_0) batch and returns (P, n_L). Rows whose
    episode has ended keep being stepped with their last observation (their
    actions are ignored), so every row's result equals a single-controller run.
    """
    p = len(envs)
    controller.reset()
    obs = []
    for env, fit, s in zip(envs, fitnesses, seeds, strict=True):
        o, info = env.reset(seed=s)
        fit.start(info)
        obs.append(np.asarray(o, dtype=np.float64))
    batch = np.stack(obs)
    alive = np.ones(p, dtype=bool)
    steps = np.zeros(p, dtype=int)
    flags = [(False, False, False)] * p
    limit = max_steps if max_steps is not None else 10**12
    t = 0
    while alive.any() and t < limit:
        actions = controller.step(batch)
        for i in np.flatnonzero(alive):
            o, r, term, trunc, info = envs[i].step(actions[i])
            steps[i] += 1
            early = fitnesses[i].update(r, info)
            batch[i] = o
            if term or trunc or early:
                alive[i] = False
                flags[i] = (bool(term), bool(trunc), bool(early))
        t += 1
    return [
        EpisodeResult(
            fitness=float(f.value),
            steps=int(steps[i]),
            terminated=flags[i][0],
            truncated=flags[i][1],
            early_stopped=flags[i][2],
            extras=f.extras(),
        )
        for i, f in enumerate(fitnesses)
    ]


@overload
def rollout(
    policy_or_controller: ControllerSource | Controller,
    task: Task | str,
    *,
    seed: int | None = ...,
    record: Literal[False] = ...,
    env: Env | None = ...,
    options: dict | None = ...,
    max_steps: int | None = ...,
) -> float: ...
@overload
def rollout(
    policy_or_controller: ControllerSource | Controller,
    task: Task | str,
    *,
    seed: int | None = ...,
    record: Literal[True],
    env: Env | None = ...,
    options: dict | None = ...,
    max_steps: int | None = ...,
) -> tuple[float, EpisodeResult]: ...
def rollout(
    policy_or_controller: ControllerSource | Controller,
    task: Task | str,
    *,
    seed: int | None = 0,
    record: bool = False,
    env: Env | None = None,
    options: dict | None = None,
    max_steps: int | None = None,
) -> float | tuple[float, EpisodeResult]:
    """Run one episode and return its fitness (and the full result when ``record``).

    ``policy_or_controller`` is a policy (anything with ``.controller()``) or a
    controller. ``task`` is a :class:`Task` or a registry name. Pass ``env`` to
    reuse an existing world; otherwise one is built for this call.
    """
    if isinstance(task, str):
        task = make_task(task)
    seed, max_steps = _check_rollout_args(policy_or_controller, task, seed, max_steps)
    ctrl = as_controller(policy_or_controller)
    own_env = env is None
    env = env if env is not None else task.make_env(seed)
    try:
        result = run_episode(
            ctrl,
            env,
            task.make_fitness(),
            seed=seed,
            options=options,
            max_steps=max_steps if max_steps is not None else task.max_steps,
            record=record,
        )
    finally:
        if own_env:
            env.close()
    return (result.fitness, result) if record else result.fitness


def _check_rollout_args(
    agent: object, task: object, seed: object, max_steps: object
) -> tuple[int | None, int | None]:
    """The checked (seed, max_steps) as Python ints (gymnasium refuses a numpy seed)."""
    from wnchl.errors import ArgumentError
    from wnchl.limits import check_seed, integer

    if not isinstance(task, Task):
        raise ArgumentError(f"rollout: task must be a Task or a task name, got {task!r}")
    if not (hasattr(agent, "controller") or hasattr(agent, "step")):
        raise ArgumentError(f"rollout: expected a policy or a controller, got {agent!r}")
    return (
        None if seed is None else check_seed(seed, "rollout: seed"),
        None if max_steps is None else integer("rollout: max_steps", max_steps, lo=1),
    )
