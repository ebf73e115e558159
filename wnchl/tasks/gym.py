"""Any Gymnasium environment with flat ``Box`` spaces, as a task: ``gym:<env id>``.

``make_task("gym:Pendulum-v1", hidden=16)`` gives a task with sizes
``(obs_dim, 16, act_dim)`` (``hidden`` may also be a sequence of layer sizes or
0 for no hidden layer), η evolved, and the env's return as fitness. Actions
leave the controller in tanh's [-1, 1] and are mapped linearly onto the
action space's bounds (dimensions with an infinite bound get the raw value).
(The other way round, wnchl's own envs as Gymnasium ids: :mod:`wnchl.gym_envs`.)
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.limits import MAX_INT, integer
from wnchl.tasks.base import ReturnFitness, Task, register_task
from wnchl.tasks.signals import Signal

PREFIX = "gym:"


def _gymnasium() -> Any:
    try:
        import gymnasium
    except ModuleNotFoundError as exc:
        raise WnchlError(
            "gym: tasks need the 'gymnasium' package (a dependency of wnchl): pip install gymnasium"
        ) from exc
    return gymnasium


def _make(env_id: str, env_kwargs: dict | None) -> Any:
    gymnasium = _gymnasium()
    try:
        return gymnasium.make(env_id, **(env_kwargs or {}))
    except gymnasium.error.Error as exc:  # unknown id, missing extra (mujoco, box2d), ...
        raise WnchlError(f"gym:{env_id}: {exc}") from exc
    except ImportError as exc:
        raise WnchlError(f"gym:{env_id}: a dependency of this env is missing ({exc})") from exc


def _box_size(space: Any, what: str, env_id: str) -> int:
    gymnasium = _gymnasium()
    if not isinstance(space, gymnasium.spaces.Box) or len(space.shape) != 1:
        raise WnchlError(
            f"gym:{env_id}: the {what} space is {space}; only flat (1-D) Box spaces are supported"
        )
    return int(space.shape[0])


class GymEnv:
    """A Gymnasium env behind the task :class:`~wnchl.tasks.base.Env` contract.

    Args:
        env_id: Gymnasium id, e.g. ``"Pendulum-v1"``.
        seed: used by the first ``reset`` that is not given a seed, so an env
            built with a seed is reproducible without further arguments.
        env_kwargs: passed to ``gymnasium.make``.
    """

    def __init__(self, env_id: str, seed: int | None = None, env_kwargs: dict | None = None):
        self.env_id = env_id
        self.env = _make(env_id, env_kwargs)
        self.observation_size = _box_size(self.env.observation_space, "observation", env_id)
        self.action_size = _box_size(self.env.action_space, "action", env_id)
        low = np.asarray(self.env.action_space.low, dtype=np.float64)
        high = np.asarray(self.env.action_space.high, dtype=np.float64)
        self._bounded = np.isfinite(low) & np.isfinite(high)
        self._low = np.where(self._bounded, low, -1.0)
        self._half = np.where(self._bounded, 0.5 * (high - low), 1.0)
        self._action_dtype = self.env.action_space.dtype
        self._pending_seed = seed

    def scale_action(self, action: np.ndarray) -> np.ndarray:
        """Map [-1, 1] onto [low, high] per dimension (clipped first).

        Dimensions with an infinite bound get the controller's value unchanged.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.action_size,):
            raise WnchlError(
                f"gym:{self.env_id}: action must have shape ({self.action_size},), got {a.shape}"
            )
        scaled = self._low + (np.clip(a, -1.0, 1.0) + 1.0) * self._half
        return np.where(self._bounded, scaled, a).astype(self._action_dtype)

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        if seed is None and self._pending_seed is not None:
            seed = self._pending_seed
        self._pending_seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        return np.asarray(obs, dtype=np.float64), dict(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(self.scale_action(action))
        return (
            np.asarray(obs, dtype=np.float64),
            float(reward),
            bool(terminated),
            bool(truncated),
            dict(info),
        )

    def close(self) -> None:
        self.env.close()


def _hidden_sizes(hidden: int | Sequence[int] | None, name: str) -> tuple[int, ...]:
    if hidden is None:
        hidden = 16
    try:
        layers = (hidden,) if isinstance(hidden, int | np.integer) else tuple(hidden)
        if isinstance(hidden, str) or not all(
            int(h) == h and not isinstance(h, bool | np.bool_) for h in layers
        ):  # `--task-arg hidden=true` is not a layer of 1
            raise TypeError
    except (TypeError, ValueError):
        raise WnchlError(
            f"task {name}: hidden must be an int or a list of ints, got {hidden!r}"
        ) from None
    if any(int(h) < 0 for h in layers):
        raise WnchlError(f"task {name}: hidden layer sizes must be >= 0, got {layers}")
    return tuple(int(h) for h in layers if int(h) > 0)


def _make_env(env_id: str, env_kwargs: dict | None, seed: int | None) -> GymEnv:
    return GymEnv(env_id, seed, env_kwargs)


def make_gym_task(
    name: str,
    *,
    hidden: int | Sequence[int] | None = 16,
    max_steps: int | None = None,
    env_kwargs: dict | None = None,
) -> Task:
    """Build the task ``gym:<id>``: sizes ``(obs, *hidden, act)``, η evolved, return fitness."""
    env_id = name[len(PREFIX) :]
    if max_steps is not None:
        max_steps = integer("max_steps", max_steps, lo=1, hi=MAX_INT, error=WnchlError)
    if not env_id:
        raise WnchlError("gym: task needs an environment id, e.g. gym:Pendulum-v1")
    probe = GymEnv(env_id, env_kwargs=env_kwargs)  # validates the id and the spaces now
    try:
        spec = probe.env.spec
        limit = max_steps or (spec.max_episode_steps if spec is not None else None) or 1000
        dt = getattr(probe.env.unwrapped, "dt", None)
        if not isinstance(dt, int | float) or dt <= 0:
            fps = probe.env.metadata.get("render_fps")
            dt = 1.0 / fps if fps else 1.0
        sizes = (probe.observation_size, *_hidden_sizes(hidden, name), probe.action_size)
        observations, actions = _signals(probe)
    finally:
        probe.close()

    return Task(
        name=name,
        sizes=sizes,
        fixed_eta=None,
        env_factory=functools.partial(_make_env, env_id, env_kwargs),  # picklable for workers
        fitness_factory=ReturnFitness,
        max_steps=int(limit),
        dt=float(dt),
        options={"env_id": env_id, "env_kwargs": dict(env_kwargs or {})},
        observations=observations,
        actions=actions,
    )


def _signals(env: GymEnv) -> tuple[tuple[Signal, ...], tuple[Signal, ...]]:
    """Inputs from the observation Box's bounds; outputs mapped as :meth:`GymEnv.scale_action`."""
    space = env.env.observation_space
    obs = tuple(
        Signal(f"obs{i}", f"{env.env_id} observation {i}", "", float(lo), float(hi))
        for i, (lo, hi) in enumerate(zip(space.low, space.high, strict=True))
    )
    acts = []
    for j, (lo, half, bounded) in enumerate(zip(env._low, env._half, env._bounded, strict=True)):
        if bounded:
            acts.append(
                Signal(
                    f"act{j}",
                    f"{env.env_id} action {j}",
                    "",
                    float(lo),
                    float(lo + 2 * half),
                    f"{float(lo)!r} + (x + 1) * {float(half)!r}",
                )
            )
        else:
            acts.append(Signal(f"act{j}", f"{env.env_id} action {j} (unbounded)", "", -1.0, 1.0))
    return obs, tuple(acts)


register_task(PREFIX, make_gym_task, prefix=True)
