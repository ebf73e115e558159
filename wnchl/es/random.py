"""Random baselines: HL-Random and NcHL-Random (every rule parameter ``U(-1, 1)``).

:class:`RandomSearch` is the same as an ask/tell "strategy" that never learns
(each generation is a fresh ``U(-r, r)`` population), useful as a control in
training curves. :func:`random_policies` builds the paper's random individuals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from wnchl.es.base import Strategy, StrategyState, popsize_at_least
from wnchl.seeding import STREAM_INIT, rng_for


@dataclass(frozen=True)
class RandomState(StrategyState):
    pass


class RandomSearch(Strategy):
    """Draws ``popsize`` genomes ``U(-init_range, init_range)`` every generation."""

    name = "random"

    def __init__(self, popsize: int = 40, init_range: float = 1.0, **_: Any) -> None:
        self.popsize = popsize_at_least("pop", popsize, 1)
        self.init_range = float(init_range)

    def init(self, seed: int, dim: int) -> RandomState:
        return RandomState(seed=int(seed), generation=0, dim=int(dim))

    def ask(self, state: RandomState) -> tuple[np.ndarray, RandomState]:
        r = self.init_range
        rng = rng_for(state.seed, STREAM_INIT, state.generation)
        return rng.uniform(-r, r, size=(self.popsize, state.dim)), state

    def update(
        self, state: RandomState, population: np.ndarray, fitness: np.ndarray
    ) -> tuple[RandomState, dict[str, float]]:
        return state, {}

    def recommended_kind(self) -> str:
        return "best sample"


def random_genomes(n: int, dim: int, *, seed: int) -> np.ndarray:
    """(n, dim) genomes, every entry ``U(-1, 1)``, from an explicit seed."""
    return rng_for(seed, STREAM_INIT, 10**6).uniform(-1.0, 1.0, size=(n, dim))


def random_policies(
    model: str,
    sizes: tuple[int, ...],
    n: int,
    *,
    seed: int,
    mw: int | None = None,
    eta: float | None = None,
    task: str | None = None,
) -> list[Any]:
    """The paper's HL-Random (``model="hl"``) / NcHL-Random (``"nchl"``) individuals.

    Every effective rule parameter is ``U(-1, 1)``; with a fixed ``eta`` the η
    column is that constant, as for the trained policies of the same task.
    """
    import wnchl

    dim = wnchl.genome_size(model, tuple(sizes), eta is not None)
    return [
        wnchl.policy_from_genome(g, model=model, sizes=tuple(sizes), mw=mw, eta=eta, task=task)
        for g in random_genomes(n, dim, seed=seed)
    ]
