"""ES1: the jgea-style (μ/μ, λ) strategy with one elite, used by the paper for the VSR.

Generation 0 is ``m`` genomes drawn ``U(-1, 1)``. After each evaluation, rank the
population (elite included, with its stored fitness); ``g_mean`` = mean of the
``n`` best; the next population is the best genome so far plus ``m - 1`` genomes
``g_mean + σ·N(0, I)``. The elite is not re-evaluated, so ``ask`` returns ``m``
genomes at generation 0 and ``m - 1`` afterwards. (The paper's text writes the
mean over ``m``; jgea's code averages the ``n`` best, which is what we do.)

A warm start (:meth:`~wnchl.es.base.Strategy.start_at`, ``wnchl train --init-policy``)
sets ``g_mean`` before the first generation, which is then the start genome and ``m - 1``
genomes ``x0 + σ·N(0, I)`` (the ``U(-1, 1)`` draw is skipped).

``elite_reeval=True`` (not the paper's) evaluates the elite again every generation
(``ask`` then returns ``m`` genomes, the elite first) and keeps the mean of all its
evaluations as its fitness: one lucky episode no longer holds the elite in place
for the rest of the run, at the cost of one evaluation per generation.

``recommend="mean"`` (not the paper's) makes ``g_mean``, the centre the next generation
is drawn around, the run's recommended solution instead of the elite. It changes
nothing in the search. On the Ant it is the steadier walker: an elite is the genome
whose one episode (or few) scored best, which favours a lucky one, while the mean of the
``n`` best averages that luck away (docs/results.md, "ES1's mean").

``sigma_decay`` < 1 (not the paper's, whose σ is fixed) shrinks σ each generation,
``σ ← max(sigma_min, σ·sigma_decay)``: late in a run the mean then takes smaller steps,
so a walker it has found is less often stepped off (docs/strategies.md, ES1).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from wnchl.errors import ConfigError
from wnchl.es.base import (
    Strategy,
    StrategyState,
    decayed_sigma,
    non_negative,
    popsize_at_least,
    positive,
)
from wnchl.seeding import STREAM_INIT, STREAM_NOISE, rng_for
from wnchl.vocab import ES1_RECOMMEND


@dataclass(frozen=True)
class ES1State(StrategyState):
    sigma: float
    mean: np.ndarray | None  # g_mean (None before the first tell, unless warm-started)
    elite: np.ndarray | None  # best genome so far
    elite_fitness: float  # its fitness (-inf before the first tell); a mean with re-evaluation
    elite_evals: int  # evaluations averaged into elite_fitness


class ES1(Strategy):
    """jgea-style ES. Paper defaults: popsize 40, parents popsize // 4, σ 0.35.

    Args:
        popsize: m, individuals per generation (elite included), >= 2.
        sigma: σ, std of the Gaussian mutation around ``g_mean`` (at the start).
        parents: n, how many of the best are averaged; default ``popsize // 4``.
        init_range: generation 0 is ``U(-init_range, init_range)``.
        elite_reeval: evaluate the elite again each generation (see the module doc).
        recommend: the solution :meth:`recommended` returns, ``"elite"`` (the paper's)
            or ``"mean"`` (``g_mean``; see the module doc).
        sigma_decay, sigma_min: σ's schedule, 1.0 = fixed (the paper's).
    """

    START_FIELD = "mean"

    name = "es1"

    def __init__(
        self,
        popsize: int = 40,
        sigma: float = 0.35,
        parents: int | None = None,
        init_range: float = 1.0,
        elite_reeval: bool = False,
        recommend: str = "elite",
        sigma_decay: float = 1.0,
        sigma_min: float = 0.0,
    ) -> None:
        self.popsize = popsize_at_least("pop", popsize, 2)
        self.sigma = positive("sigma", sigma)
        self.parents = max(1, self.popsize // 4) if parents is None else int(parents)
        if not 1 <= self.parents <= self.popsize:
            raise ConfigError(f"parents must be in [1, pop = {self.popsize}], got {parents}")
        self.init_range = positive("init_range", init_range)
        self.elite_reeval = bool(elite_reeval)
        if recommend not in ES1_RECOMMEND:
            raise ConfigError(
                f"recommend must be one of {', '.join(ES1_RECOMMEND)}, got {recommend!r}"
            )
        self.recommend = recommend
        self.sigma_decay = positive("sigma_decay", sigma_decay)
        if self.sigma_decay > 1.0:
            raise ConfigError(f"sigma_decay must be in (0, 1], got {sigma_decay}")
        self.sigma_min = non_negative("sigma_min", sigma_min)
        if self.sigma_min > self.sigma:
            raise ConfigError(f"sigma_min ({sigma_min}) must not exceed sigma ({sigma})")

    def init(self, seed: int, dim: int) -> ES1State:
        return ES1State(
            seed=int(seed),
            generation=0,
            dim=int(dim),
            sigma=self.sigma,
            mean=None,
            elite=None,
            elite_fitness=-np.inf,
            elite_evals=0,
        )

    def ask(self, state: ES1State) -> tuple[np.ndarray, ES1State]:
        if state.mean is None:
            rng = rng_for(state.seed, STREAM_INIT, state.generation)
            r = self.init_range
            pop = rng.uniform(-r, r, size=(self.popsize, state.dim))
        else:
            rng = rng_for(state.seed, STREAM_NOISE, state.generation)
            noise = rng.standard_normal((self.popsize - 1, state.dim))
            pop = state.mean[None, :] + state.sigma * noise
            if state.elite is None:
                # A warm start (start_at): generation 0 is the start genome and m - 1
                # mutants of it, so the run's elite is never worse than where it started.
                pop = np.vstack([state.mean[None, :], pop])
            elif self.elite_reeval:
                pop = np.vstack([state.elite[None, :], pop])
        return pop, state

    def update(
        self, state: ES1State, population: np.ndarray, f: np.ndarray
    ) -> tuple[ES1State, dict[str, float]]:
        elite_evals = 1
        if state.elite is not None:
            if self.elite_reeval:
                # Row 0 is the elite, evaluated again: it competes with its mean fitness.
                n = state.elite_evals
                f = f.copy()
                f[0] = (n * state.elite_fitness + f[0]) / (n + 1)
                elite_evals = n + 1
            else:
                # The elite competes with its stored fitness (it is not re-evaluated).
                population = np.vstack([state.elite[None, :], population])
                f = np.concatenate([[state.elite_fitness], f])
                elite_evals = state.elite_evals
        # Best first; stable so that ties keep the elite (index 0) in front.
        order = np.argsort(-f, kind="stable")
        mean = population[order[: self.parents]].mean(axis=0)
        best = int(order[0])
        kept = state.elite is not None and best == 0
        new = replace(
            state,
            sigma=decayed_sigma(state.sigma, self.sigma_decay, self.sigma_min),
            mean=mean,
            elite=population[best].copy(),
            elite_fitness=float(f[best]),
            elite_evals=elite_evals if kept else 1,
        )
        # elite_evals: the episodes behind elite_fitness (1 for a new elite): how settled
        # the elite is, which its held-out score follows (docs/results.md, confirm).
        return new, {
            "sigma": state.sigma,
            "elite_fitness": float(f[best]),
            "elite_evals": new.elite_evals,
        }

    def recommended(self, state: ES1State) -> np.ndarray | None:
        if self.recommend == "mean":
            return None if state.elite is None else state.mean  # None: nothing told yet
        return state.elite

    def recommended_kind(self) -> str:
        return self.recommend
