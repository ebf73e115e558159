"""The ask/tell protocol shared by every strategy, over an explicit state value.

In the manner of evosax: a strategy object holds only hyper-parameters; everything
that changes during a run lives in a frozen dataclass state whose fields are plain
numbers and NumPy arrays (never live objects), and every step returns a new state::

    state = es.init(seed, dim)
    pop, state = es.ask(state)          # (P, D) genomes to evaluate
    state, metrics = es.tell(state, pop, fitness)   # fitness: (P,), higher is better
    x = es.recommended(state)           # the solution a user should take away

:meth:`Strategy.tell` validates the fitness, calls the strategy's :meth:`~Strategy.update`
and counts the generation (in this one place). A checkpoint stores the state's fields
(:mod:`wnchl.checkpoint`: arrays in npz, scalars in JSON), so a resumed run continues
exactly. Every random draw comes from :func:`wnchl.seeding.rng_for` keyed by
(seed, stream, generation, ...), so a run's history does not depend on how (or how
often) it was interrupted.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from wnchl.errors import ConfigError


@dataclass(frozen=True)
class StrategyState:
    """Fields every strategy state has. Subclasses add their own (numbers, arrays, None).

    ``MATRICES`` names the array fields of shape (dim, dim); every other array field
    has shape (dim,) unless :meth:`shapes` says otherwise.
    """

    seed: int
    generation: int
    dim: int

    MATRICES: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def array_shape(cls, name: str, dim: int) -> tuple[int, ...]:
        """The shape of array field ``name`` (checked when a checkpoint is read)."""
        return (dim, dim) if name in cls.MATRICES else (dim,)


class Strategy:
    """What the training loop needs of a strategy; subclasses implement
    :meth:`init`, :meth:`ask` and :meth:`update` (and :meth:`recommended`)."""

    name: str = ""
    popsize: int = 0

    def init(self, seed: int, dim: int) -> Any:
        raise NotImplementedError

    def ask(self, state: Any) -> tuple[np.ndarray, Any]:
        raise NotImplementedError

    def update(
        self, state: Any, population: np.ndarray, fitness: np.ndarray
    ) -> tuple[Any, dict[str, float]]:
        """The strategy's own step; ``fitness`` is validated, the generation is not counted."""
        raise NotImplementedError

    def tell(
        self, state: Any, population: np.ndarray, fitness: np.ndarray
    ) -> tuple[Any, dict[str, float]]:
        """Validate, update, and count the generation (the one place it is counted)."""
        population = np.asarray(population, dtype=np.float64)
        f = check_fitness(population, fitness)
        new, metrics = self.update(state, population, f)
        return dataclasses.replace(new, generation=state.generation + 1), metrics

    # The state field a warm start sets (the search distribution's centre); None: the
    # strategy has no start point (random search).
    START_FIELD: ClassVar[str | None] = None

    def start_at(self, state: Any, x0: np.ndarray) -> Any:
        """``state`` (fresh from :meth:`init`) with the search started at genome ``x0``: a
        warm start, e.g. from a trained policy (``wnchl train --init-policy``)."""
        if self.START_FIELD is None:
            raise ConfigError(f"{self.name} has no start point to set (no --init-policy)")
        if state.generation != 0:
            raise ConfigError("a warm start applies to a new run only")
        x0 = np.array(x0, dtype=np.float64).reshape(-1)
        if x0.shape != (state.dim,) or not np.all(np.isfinite(x0)):
            raise ConfigError(f"start genome must be {state.dim} finite numbers, got {x0.shape}")
        return dataclasses.replace(state, **{self.START_FIELD: x0})

    def recommended(self, state: Any) -> np.ndarray | None:
        """The solution to deploy/test: the distribution mean, or the elite for ES1.

        None when the strategy has none (random search; or before the first tell).
        """
        return None

    def recommended_kind(self) -> str:
        """What :meth:`recommended` returns, for logs and reports ("mean", "elite"...)."""
        return "mean"


def check_fitness(population: np.ndarray, fitness: np.ndarray) -> np.ndarray:
    """Validate a tell() call: one finite fitness per genome."""
    f = np.asarray(fitness, dtype=np.float64)
    if f.ndim != 1 or population.ndim != 2 or f.shape[0] != population.shape[0]:
        raise ValueError(f"tell: population {population.shape} and fitness {f.shape} do not match")
    if not np.all(np.isfinite(f)):
        bad = np.flatnonzero(~np.isfinite(f)).tolist()
        raise ValueError(f"tell: non-finite fitness at indices {bad}")
    return f


def centred_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks mapped linearly onto [-0.5, 0.5] (lowest -> -0.5, highest -> 0.5).

    Ties are broken by position (stable sort), as in OpenAI-ES.
    """
    x = np.asarray(x)
    n = x.shape[0]
    ranks = np.empty(n, dtype=np.float64)
    ranks[np.argsort(x, kind="stable")] = np.arange(n, dtype=np.float64)
    if n == 1:
        return np.zeros(1)
    return ranks / (n - 1) - 0.5


def antithetic(half: np.ndarray) -> np.ndarray:
    """Mirrored noise from ``half`` (h, D): rows [ε_1..ε_h, -ε_1..-ε_h]."""
    return np.concatenate([half, -half])


# The smallest σ a decaying schedule reaches: never 0, which a checkpoint refuses.
SIGMA_TINY = float(np.finfo(np.float64).tiny)


def decayed_sigma(sigma: float, decay: float, floor: float) -> float:
    """One generation of a σ schedule: ``max(floor, σ·decay)`` while σ is above the floor
    (decay 1 = fixed), never below :data:`SIGMA_TINY`. (ES2 keeps its own rule, the
    reference code's, which may step once below its floor.)"""
    if decay == 1.0 or sigma <= floor:
        return sigma
    return max(floor, sigma * decay, SIGMA_TINY)


def positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not (value > 0 and np.isfinite(value)):
        raise ConfigError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def non_negative(name: str, value: float) -> float:
    if isinstance(value, bool) or not (value >= 0 and np.isfinite(value)):
        raise ConfigError(f"{name} must be a non-negative number, got {value!r}")
    return float(value)


def fraction(name: str, value: float, *, closed: bool = False) -> float:
    """A number in [0, 1) ([0, 1] with ``closed``)."""
    ok = 0 <= value <= 1 if closed else 0 <= value < 1
    if isinstance(value, bool) or not (np.isfinite(value) and ok):
        interval = "[0, 1]" if closed else "[0, 1)"
        raise ConfigError(f"{name} must be in {interval}, got {value!r}")
    return float(value)


def popsize_at_least(name: str, value: int, minimum: int, *, even: bool = False) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if even and value % 2:
        raise ConfigError(f"{name} must be even (antithetic pairs), got {value}")
    return int(value)
