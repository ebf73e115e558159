"""ES2: OpenAI-ES as in Najarro & Risi (2020), used by the paper for the Ant.

θ₀ ~ N(0, I). Each generation draws m/2 noise vectors ε and their negatives
(antithetic pairs), evaluates ``θ + σε_i``, shapes the fitness into centred ranks
``r_i`` in [-0.5, 0.5] and steps ``θ ← θ + lr / (m·σ) · Σ r_i ε_i``. Then
``lr ← lr·lr_decay`` while ``lr > lr_min`` and ``σ ← σ·sigma_decay`` while
``σ > sigma_min``. The noise is regenerated from (seed, generation) in ``tell``
rather than kept in the state, so checkpoints stay small. (The NCHL reference code
passes ``θ+σε`` instead of ``ε`` to the update; we follow Najarro's formula.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from wnchl.es.base import (
    Strategy,
    StrategyState,
    antithetic,
    centred_ranks,
    popsize_at_least,
    positive,
)
from wnchl.seeding import STREAM_INIT, STREAM_NOISE, rng_for


@dataclass(frozen=True)
class ES2State(StrategyState):
    theta: np.ndarray
    sigma: float
    lr: float


class ES2(Strategy):
    """OpenAI-ES. Paper defaults: popsize 500, σ 0.1, lr 0.2, decays 0.995 / 0.999.

    Args:
        popsize: m, even (m/2 antithetic pairs).
        sigma: initial noise std σ; decays by ``sigma_decay`` while > ``sigma_min``.
        lr: initial learning rate; decays by ``lr_decay`` while > ``lr_min``.
        init_std: θ₀ ~ N(0, init_std²·I).
    """

    START_FIELD = "theta"

    name = "es2"

    def __init__(
        self,
        popsize: int = 500,
        sigma: float = 0.1,
        lr: float = 0.2,
        lr_decay: float = 0.995,
        sigma_decay: float = 0.999,
        lr_min: float = 0.001,
        sigma_min: float = 0.01,
        init_std: float = 1.0,
    ) -> None:
        self.popsize = popsize_at_least("pop", popsize, 2, even=True)
        self.sigma = positive("sigma", sigma)
        self.lr = positive("lr", lr)
        self.lr_decay = positive("lr_decay", lr_decay)
        self.sigma_decay = positive("sigma_decay", sigma_decay)
        self.lr_min = float(lr_min)
        self.sigma_min = float(sigma_min)
        self.init_std = float(init_std)

    def init(self, seed: int, dim: int) -> ES2State:
        theta = self.init_std * rng_for(seed, STREAM_INIT, 0).standard_normal(dim)
        return ES2State(
            seed=int(seed),
            generation=0,
            dim=int(dim),
            theta=theta,
            sigma=self.sigma,
            lr=self.lr,
        )

    def noise(self, state: ES2State) -> np.ndarray:
        """The generation's (m, D) noise: rows [ε_1..ε_h, -ε_1..-ε_h]."""
        half = rng_for(state.seed, STREAM_NOISE, state.generation).standard_normal(
            (self.popsize // 2, state.dim)
        )
        return antithetic(half)

    def ask(self, state: ES2State) -> tuple[np.ndarray, ES2State]:
        return state.theta[None, :] + state.sigma * self.noise(state), state

    def update(
        self, state: ES2State, population: np.ndarray, f: np.ndarray
    ) -> tuple[ES2State, dict[str, float]]:
        eps = self.noise(state)
        if population.shape != eps.shape:
            raise ValueError(f"tell: expected population {eps.shape}, got {population.shape}")
        r = centred_ranks(f)
        step = state.lr / (self.popsize * state.sigma) * (eps.T @ r)
        lr = state.lr * self.lr_decay if state.lr > self.lr_min else state.lr
        sigma = state.sigma * self.sigma_decay if state.sigma > self.sigma_min else state.sigma
        new = replace(state, theta=state.theta + step, sigma=sigma, lr=lr)
        return new, {"sigma": state.sigma, "lr": state.lr}

    def recommended(self, state: ES2State) -> np.ndarray:
        return state.theta
