"""Evolution strategies behind one ask/tell interface (see :mod:`wnchl.es.base`)."""

from __future__ import annotations

from typing import Any

from wnchl.errors import ConfigError
from wnchl.es.base import Strategy, StrategyState, centred_ranks
from wnchl.es.cmaes import CMAES
from wnchl.es.es1 import ES1
from wnchl.es.es2 import ES2
from wnchl.es.openai_es import OpenAIES
from wnchl.es.pgpe import PGPE
from wnchl.es.random import RandomSearch, random_policies
from wnchl.limits import check_strategy_params, integer

# name -> (class, fixed keyword arguments, hyper-parameters a user may set)
_REGISTRY: dict[str, tuple[type, dict[str, Any], set[str]]] = {
    "es1": (
        ES1,
        {},
        {
            "popsize",
            "sigma",
            "parents",
            "init_range",
            "elite_reeval",
            "recommend",
            "sigma_decay",
            "sigma_min",
        },
    ),
    "es2": (
        ES2,
        {},
        {"popsize", "sigma", "lr", "lr_decay", "sigma_decay", "lr_min", "sigma_min", "init_std"},
    ),
    "cmaes": (CMAES, {"separable": False}, {"popsize", "sigma", "init_range", "init_std"}),
    "sep-cmaes": (CMAES, {"separable": True}, {"popsize", "sigma", "init_range", "init_std"}),
    "pgpe": (
        PGPE,
        {},
        {
            "popsize",
            "max_speed",
            "lr",
            "momentum",
            "sigma",
            "sigma_lr",
            "sigma_max_change",
            "init_std",
        },
    ),
    "openai-es": (
        OpenAIES,
        {},
        {
            "popsize",
            "sigma",
            "lr",
            "weight_decay",
            "beta1",
            "beta2",
            "sigma_decay",
            "sigma_min",
            "init_std",
        },
    ),
    "random": (RandomSearch, {}, {"popsize", "init_range"}),
}
# Strategies whose defaults depend on the genome size take ``dim``.
_TAKES_DIM = {"cmaes", "sep-cmaes", "pgpe"}

STRATEGIES = tuple(_REGISTRY)


def make_strategy(name: str, *, dim: int | None = None, **params: Any) -> Strategy:
    """Build a strategy by name; ``params`` with value None take the strategy's default.

    ``dim`` (the genome size) resolves defaults that depend on it (CMA-ES popsize).
    Which hyper-parameters each strategy takes: see ``_REGISTRY`` and docs/strategies.md.
    """
    if dim is not None:
        dim = integer("dim (the genome size)", dim, lo=1, error=ConfigError)
    p = {k: v for k, v in params.items() if v is not None}
    check_strategy_params(p)
    if name not in _REGISTRY:
        raise ConfigError(f"unknown strategy {name!r} (known: {', '.join(STRATEGIES)})")
    cls, fixed, allowed = _REGISTRY[name]
    extra = sorted(set(p) - allowed)
    if extra:
        raise ConfigError(f"strategy {name} does not take {', '.join(extra)}")
    if name in _TAKES_DIM:
        p["dim"] = dim
    return cls(**fixed, **p)


def strategy_params(name: str) -> set[str]:
    """The hyper-parameters strategy ``name`` accepts."""
    return set(_REGISTRY[name][2])


def state_classes() -> dict[str, type[StrategyState]]:
    """Every strategy state class by its class name (what a checkpoint records)."""
    from wnchl.es.cmaes import CMAState, SepCMAState
    from wnchl.es.es1 import ES1State
    from wnchl.es.es2 import ES2State
    from wnchl.es.openai_es import OpenAIESState
    from wnchl.es.pgpe import PGPEState
    from wnchl.es.random import RandomState

    classes = (ES1State, ES2State, CMAState, SepCMAState, PGPEState, OpenAIESState, RandomState)
    return {c.__name__: c for c in classes}


__all__ = [
    "CMAES",
    "ES1",
    "ES2",
    "PGPE",
    "STRATEGIES",
    "OpenAIES",
    "RandomSearch",
    "Strategy",
    "StrategyState",
    "centred_ranks",
    "make_strategy",
    "random_policies",
    "state_classes",
    "strategy_params",
]
