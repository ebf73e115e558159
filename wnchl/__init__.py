"""wnchl: neuron-centric Hebbian controllers, trained with ES, exported as verified C.

The stable public API::

    policy = wnchl.make_policy("wnchl", (28, 128, 64, 8), rules, mw=2)
    ctrl = policy.controller(); ctrl.reset(); action = ctrl.step(obs)
    policy.save("ant.policy"); policy = wnchl.load_policy("ant.policy")
    fitness = wnchl.rollout(policy, wnchl.make_task("ant-medium"), seed=0)

Names are imported on first use (PEP 562), so ``import wnchl`` and the ``wnchl``
command start in milliseconds: a Ctrl-C during start-up reaches the command line's
handler ("interrupted", exit 130) instead of interrupting numpy's import.
"""

from __future__ import annotations

import importlib
import typing as _typing

if _typing.TYPE_CHECKING:
    from collections.abc import Sequence
    from importlib.abc import Loader
    from importlib.machinery import ModuleSpec
    from types import ModuleType

from wnchl.errors import ArgumentError, ConfigError, PolicyFileError, WnchlError

__version__ = "0.1.0"

_LAZY = {
    "genome_size": "wnchl.nets",
    "param_counts": "wnchl.nets",
    "table1": "wnchl.nets",
    "Policy": "wnchl.policy",
    "batch_controller": "wnchl.policy",
    "load_policy": "wnchl.policy",
    "make_policy": "wnchl.policy",
    "policy_from_genome": "wnchl.policy",
    "Task": "wnchl.tasks.base",
    "make_task": "wnchl.tasks.base",
    "register_task": "wnchl.tasks.base",
    "task_names": "wnchl.tasks.base",
    "rollout": "wnchl.tasks.runner",
}


TYPE_CHECKING = False  # not typing's: importing typing costs start-up time (see above)


def __getattr__(name: str) -> object:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif not name.startswith("__"):  # a submodule: wnchl.nets.Net works without importing it
        try:
            value = importlib.import_module(f"wnchl.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"wnchl.{name}":
                raise
            raise AttributeError(f"module 'wnchl' has no attribute {name!r}") from None
    else:
        raise AttributeError(f"module 'wnchl' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


class _RegisterEnvs:
    """Registers the wnchl/... Gymnasium ids (:mod:`wnchl.gym_envs`) the moment gymnasium
    is imported: ``import wnchl`` must not import gymnasium itself (0.2-0.5 s, which the
    command line would pay on every start), yet ``gymnasium.make("wnchl/...")`` must work
    whichever of the two a user imports first. A ``sys.meta_path`` finder that wraps
    gymnasium's own loader, used once and then removed."""

    def find_spec(
        self, name: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if name != "gymnasium":
            return None
        import importlib.util
        import sys

        if self in sys.meta_path:
            sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _typing.cast("Loader", _LoadThenRegister(spec.loader))
        return spec


class _LoadThenRegister:
    def __init__(self, loader: object) -> None:
        self._loader = loader

    def create_module(self, spec: object) -> object:
        return self._loader.create_module(spec)  # type: ignore[attr-defined]

    def exec_module(self, module: object) -> None:
        self._loader.exec_module(module)  # type: ignore[attr-defined]
        from wnchl.gym_envs import register_envs

        register_envs(module)

    def __getattr__(self, name: str) -> object:  # resource readers and the like
        return getattr(self._loader, name)


def _hook_gymnasium() -> None:
    import sys

    if "gymnasium" in sys.modules:
        from wnchl.gym_envs import register_envs

        register_envs(sys.modules["gymnasium"])
    elif not any(isinstance(f, _RegisterEnvs) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterEnvs())


_hook_gymnasium()


if TYPE_CHECKING:
    from wnchl.nets import genome_size, param_counts, table1
    from wnchl.policy import (
        Policy,
        batch_controller,
        load_policy,
        make_policy,
        policy_from_genome,
    )
    from wnchl.tasks.base import Task, make_task, register_task, task_names
    from wnchl.tasks.runner import rollout

__all__ = [
    "ArgumentError",
    "ConfigError",
    "Policy",
    "PolicyFileError",
    "Task",
    "WnchlError",
    "batch_controller",
    "genome_size",
    "load_policy",
    "make_policy",
    "make_task",
    "param_counts",
    "policy_from_genome",
    "register_task",
    "rollout",
    "table1",
    "task_names",
]
