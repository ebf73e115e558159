"""PGPE with ClipUp (Sehnke et al. 2010; Toklu et al. 2020), as pgpelib / EvoTorch run it.

A separable Gaussian N(μ, diag(s²)) is sampled in antithetic pairs ``μ ± s·ε_i``
(i = 1..m/2). Fitness is shaped into centred ranks r (in [-0.5, 0.5]); with
``r⁺_i``, ``r⁻_i`` the ranks of the two ends of pair i and ``δ_i = s·ε_i``:

    g_μ = 1/h Σ_i (r⁺_i − r⁻_i)/2 · δ_i
    g_s = 1/h Σ_i ((r⁺_i + r⁻_i)/2 − mean(r)) · (δ_i² − s²)/s

ClipUp moves the centre: ``v ← clip(momentum·v + lr·g_μ/‖g_μ‖, max_speed)``,
``μ ← μ + v`` (clip = rescale to norm ``max_speed`` if longer), so a step's length
never depends on the fitness scale. The stdev follows plain gradient ascent,
``s ← s + sigma_lr·g_s``, each entry clipped to within ``sigma_max_change`` (20 %)
of its old value.

Defaults follow the ClipUp paper's rules of thumb: ``lr = max_speed / 2`` and an
initial radius ‖s‖ = 15·max_speed, i.e. ``s₀ = 15·max_speed/√D`` per coordinate
(``sigma`` sets it directly). ``max_speed`` 0.15 is pgpelib's default (its PyBullet
humanoid setting); MuJoCo linear policies with normalised observations used 0.015,
but our genome (Hebbian rule coefficients of order 1) moves on the larger scale.
The centre starts at ``init_std·N(0, I)`` (default 1, as ES2's θ₀).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from wnchl.es.base import (
    Strategy,
    StrategyState,
    antithetic,
    centred_ranks,
    fraction,
    non_negative,
    popsize_at_least,
    positive,
)
from wnchl.seeding import STREAM_INIT, STREAM_NOISE, rng_for


@dataclass(frozen=True)
class PGPEState(StrategyState):
    center: np.ndarray  # μ
    stdev: np.ndarray  # s, per coordinate
    velocity: np.ndarray  # ClipUp's v


class PGPE(Strategy):
    """PGPE + ClipUp (maximising).

    Args:
        popsize: m, even (m/2 antithetic pairs).
        max_speed: ClipUp's bound on the centre's step length (L2).
        lr: ClipUp's step size (default ``max_speed / 2``).
        momentum: ClipUp's momentum (0.9).
        sigma: initial stdev per coordinate (default ``15·max_speed/√D``).
        sigma_lr: learning rate of the stdev (0.1).
        sigma_max_change: largest relative change of a stdev entry per generation (0.2).
        init_std: the centre starts at ``N(0, init_std²·I)`` (0 = the origin).
        dim: the genome size, to resolve the default ``sigma`` (else at :meth:`init`).
    """

    START_FIELD = "center"

    name = "pgpe"

    def __init__(
        self,
        popsize: int = 100,
        max_speed: float = 0.15,
        lr: float | None = None,
        momentum: float = 0.9,
        sigma: float | None = None,
        sigma_lr: float = 0.1,
        sigma_max_change: float = 0.2,
        init_std: float = 1.0,
        dim: int | None = None,
    ) -> None:
        self.popsize = popsize_at_least("pop", popsize, 2, even=True)
        self.max_speed = positive("max_speed", max_speed)
        self.lr = self.max_speed / 2 if lr is None else positive("lr", lr)
        self.momentum = fraction("momentum", momentum)
        self.sigma = None if sigma is None else positive("sigma", sigma)
        if self.sigma is None and dim is not None:
            self.sigma = self.default_sigma(dim)
        self.sigma_lr = fraction("sigma_lr", sigma_lr, closed=True)
        self.sigma_max_change = positive("sigma_max_change", sigma_max_change)
        self.init_std = non_negative("init_std", init_std)

    def default_sigma(self, dim: int) -> float:
        return 15 * self.max_speed / math.sqrt(dim)

    def init(self, seed: int, dim: int) -> PGPEState:
        if self.sigma is None:
            self.sigma = self.default_sigma(dim)
        center = self.init_std * rng_for(seed, STREAM_INIT, 0).standard_normal(dim)
        return PGPEState(
            seed=int(seed),
            generation=0,
            dim=int(dim),
            center=center,
            stdev=np.full(dim, self.sigma),
            velocity=np.zeros(dim),
        )

    def scaled_noise(self, state: PGPEState) -> np.ndarray:
        """The generation's (m/2, D) half of the perturbations, ``s·ε_i``."""
        h = self.popsize // 2
        eps = rng_for(state.seed, STREAM_NOISE, state.generation).standard_normal((h, state.dim))
        return eps * state.stdev

    def ask(self, state: PGPEState) -> tuple[np.ndarray, PGPEState]:
        return state.center + antithetic(self.scaled_noise(state)), state

    def update(
        self, state: PGPEState, population: np.ndarray, f: np.ndarray
    ) -> tuple[PGPEState, dict[str, float]]:
        delta = self.scaled_noise(state)
        h = delta.shape[0]
        want = (2 * h, state.dim)
        if population.shape != want:
            raise ValueError(f"tell: expected population {want}, got {population.shape}")
        r = centred_ranks(f)
        plus, minus = r[:h], r[h:]
        s = state.stdev
        g_mu = ((plus - minus) / 2) @ delta / h
        g_s = ((plus + minus) / 2 - r.mean()) @ ((delta**2 - s**2) / s) / h
        norm = float(np.sqrt(g_mu @ g_mu))
        v = self.momentum * state.velocity
        if norm > 0:  # all fitnesses tied: no direction, the momentum alone moves on
            v = v + self.lr * (g_mu / norm)
        speed = float(np.sqrt(v @ v))
        if speed > self.max_speed:
            v = v * (self.max_speed / speed)
        change = self.sigma_max_change
        stdev = np.clip(s + self.sigma_lr * g_s, s * (1 - change), s * (1 + change))
        new = replace(state, center=state.center + v, stdev=stdev, velocity=v)
        metrics = {"sigma": float(s.mean()), "speed": min(speed, self.max_speed)}
        return new, metrics

    def recommended(self, state: PGPEState) -> np.ndarray:
        return state.center
