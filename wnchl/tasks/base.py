"""Tasks by name: what a controller must look like for a task and how it is scored.

A :class:`Task` bundles the preset's layer sizes and fixed η (if any) with a
factory for environments and a factory for fitness trackers. Environments follow
Gymnasium's contract (``reset(seed=, options=) -> obs, info``;
``step(a) -> obs, reward, terminated, truncated, info``); the built-in ones (Ant, VSR)
are ``gymnasium.Env`` subclasses (:mod:`wnchl.gym_envs`), a plugin's env need not be.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from wnchl.errors import ArgumentError, WnchlError

if TYPE_CHECKING:
    from wnchl.tasks.signals import Signal


class Env(Protocol):
    """The Gymnasium-style environment contract every task's env follows."""

    observation_size: int
    action_size: int

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]: ...

    def close(self) -> None: ...


class Fitness(Protocol):
    """Turns one episode's stream of (reward, info) into the task's fitness.

    ``start`` sees the info returned by ``reset``; ``update`` sees each step's
    reward and info and returns True to end the episode early (the Ant's
    no-progress rule, for example). ``value`` is the fitness so far; ``extras``
    are other figures worth reporting (the env's own return, velocity, ...).
    """

    def start(self, info: dict) -> None: ...

    def update(self, reward: float, info: dict) -> bool: ...

    @property
    def value(self) -> float: ...

    def extras(self) -> dict[str, float]: ...


class ReturnFitness:
    """Fitness = sum of the env's rewards (the default for Gymnasium tasks)."""

    def __init__(self) -> None:
        self._total = 0.0

    def start(self, info: dict) -> None:
        self._total = 0.0

    def update(self, reward: float, info: dict) -> bool:
        self._total += float(reward)
        return False

    @property
    def value(self) -> float:
        return self._total

    def extras(self) -> dict[str, float]:
        return {"env_return": self._total}


@dataclass(frozen=True)
class Task:
    """A named task: network sizes, η setting, env and fitness factories.

    Attributes:
        name: registry name, e.g. ``"ant-medium"``.
        sizes: layer sizes ``(n_0, ..., n_L)`` of the preset's network.
        fixed_eta: the η shared by every neuron (VSR: 0.1), or None when η is evolved.
        env_factory: ``env_factory(seed)`` builds one environment (one physics world).
        fitness_factory: builds a fresh :class:`Fitness` tracker per episode.
        max_steps: episode length limit in control steps.
        dt: control period in seconds (for reporting rates).
        options: extra preset settings (sensor config, terrain, ...), for the record.
        fitness_unit: what the fitness counts, for axis labels and for keeping apart
            runs whose fitness values cannot be compared: ``"m"`` (VSR: metres walked),
            ``"progress"`` (the Ant's progress reward), ``"return"`` (an env's return).
        observations, actions: what each input / output value is (sensor, unit, range,
            scaling; :mod:`wnchl.tasks.signals`), in the controller's order; empty when
            the task does not say (:meth:`signals` then names them by index).
    """

    name: str
    sizes: tuple[int, ...]
    fixed_eta: float | None
    env_factory: Callable[[int | None], Env]
    fitness_factory: Callable[[], Fitness] = ReturnFitness
    max_steps: int = 1000
    dt: float = 1.0
    options: dict[str, Any] = field(default_factory=dict)
    observations: tuple[Signal, ...] = ()
    actions: tuple[Signal, ...] = ()
    fitness_unit: str = "return"

    @property
    def fitness_label(self) -> str:
        """An axis label for this task's fitness, unit included."""
        return fitness_label(self.fitness_unit)

    def signals(self) -> tuple[tuple[Signal, ...], tuple[Signal, ...]]:
        """(inputs, outputs): the task's own descriptions, or index-only ones."""
        from wnchl.tasks.signals import generic

        obs = self.observations or generic(self.n_in, "input")
        act = self.actions or generic(self.n_out, "output")
        if len(obs) != self.n_in or len(act) != self.n_out:
            raise WnchlError(
                f"task {self.name}: describes {len(obs)} inputs / {len(act)} outputs, "
                f"its net has {self.n_in} / {self.n_out}"
            )
        return obs, act

    def make_env(self, seed: int | None = None) -> Env:
        """Build one environment. Reuse it across episodes: ``env.reset(seed=...)``."""
        return self.env_factory(seed)

    def make_fitness(self) -> Fitness:
        return self.fitness_factory()

    @property
    def n_in(self) -> int:
        return self.sizes[0]

    @property
    def n_out(self) -> int:
        return self.sizes[-1]


FITNESS_LABELS = {
    "m": "distance walked (m)",
    "progress": "progress (Ant reward, Σ Δ distance / 0.0165 s)",
    "return": "return (sum of rewards)",
}


def fitness_label(unit: str) -> str:
    """Axis label of a fitness unit (:attr:`Task.fitness_unit`)."""
    return FITNESS_LABELS.get(unit, f"fitness ({unit})")


_EXACT: dict[str, Callable[..., Task]] = {}
_PREFIX: dict[str, Callable[..., Task]] = {}
_LOADED = False


def register_task(name: str, factory: Callable[..., Task], *, prefix: bool = False) -> None:
    """Register ``factory(name, **kwargs) -> Task`` under an exact name or a prefix.

    Prefix factories (``"gym:"``, ``"hilly-"`` style) receive the full name.
    """
    if not isinstance(name, str) or not name:
        raise ArgumentError(f"register_task: name must be a non-empty str, got {name!r}")
    if not callable(factory):
        raise ArgumentError(f"register_task: factory must be callable, got {factory!r}")
    (_PREFIX if prefix else _EXACT)[name] = factory


def _load_builtin_tasks() -> None:
    global _LOADED
    if _LOADED:
        return
    _LOADED = True
    import importlib

    # Each module registers its presets on import (gymnasium itself loads on first use).
    for mod in ("wnchl.tasks.ant", "wnchl.tasks.vsr", "wnchl.tasks.gym"):
        importlib.import_module(mod)


def policy_task_kwargs(
    policy: object, name: str | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The task options a policy runs with: those it was trained with when ``name`` is its
    own task (``policy.meta["task_kwargs"]``, e.g. a gym task's ``hidden``, a short
    ``episode_steps``), then ``overrides`` on top."""
    name = name or getattr(policy, "task", None)
    kwargs: dict[str, Any] = {}
    meta = getattr(policy, "meta", None) or {}
    if name == getattr(policy, "task", None) and isinstance(meta.get("task_kwargs"), dict):
        kwargs = dict(meta["task_kwargs"])
    return {**kwargs, **(overrides or {})}


def task_for_policy(
    policy: object, name: str | None = None, overrides: dict[str, Any] | None = None
) -> Task:
    """The task a policy runs on: ``name``, or the one it was trained for, with the
    options of :func:`policy_task_kwargs` (so the rebuilt task has the policy's sizes)."""
    name = name or getattr(policy, "task", None)
    if not name:
        raise WnchlError("the policy does not record its task; pass --task")
    task = make_task(name, **policy_task_kwargs(policy, name, overrides))
    sizes = tuple(getattr(policy, "sizes", task.sizes))
    if sizes != tuple(task.sizes):
        raise WnchlError(
            f"policy sizes {'-'.join(map(str, sizes))} do not fit task {name} "
            f"({'-'.join(map(str, task.sizes))})"
        )
    return task


def task_names() -> list[str]:
    """Every registered exact task name, sorted (prefix families are listed as 'prefix*')."""
    _load_builtin_tasks()
    return sorted(_EXACT) + sorted(p + "*" for p in _PREFIX)


def make_task(name: str, **kwargs: Any) -> Task:
    """Look up a task by name.

    E.g. ``make_task("ant-medium")`` or ``make_task("gym:Pendulum-v1", hidden=16)``.
    """
    if not isinstance(name, str):
        raise ArgumentError(f"task name must be a str, got {name!r}")
    _load_builtin_tasks()
    factory = _EXACT.get(name)
    if factory is None:
        factory = next((f for p, f in _PREFIX.items() if name.startswith(p)), None)
    if factory is not None:
        try:
            task = factory(name, **kwargs)
        except TypeError as exc:  # a task option this task does not have, or of a wrong type
            if "unexpected keyword argument" not in str(exc):
                raise ArgumentError(f"task {name}: bad option ({exc})") from None
            bad = str(exc).rsplit("argument", 1)[-1].strip()
            raise WnchlError(f"task {name} has no option {bad}") from None
        except ValueError as exc:  # an option value the factory cannot use
            if isinstance(exc, WnchlError):
                raise
            raise ArgumentError(f"task {name}: bad option ({exc})") from None
        if not isinstance(task, Task):  # a registered factory must build one
            raise WnchlError(f"task {name}: its factory returned {type(task).__name__}, not a Task")
        return task
    known = ", ".join(task_names()) or "none"
    raise WnchlError(f"unknown task {name!r} (known: {known})")
