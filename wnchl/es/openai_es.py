"""OpenAI-ES with Adam and weight decay (Salimans et al. 2017, ``es_distributed``).

Antithetic pairs ``θ ± σε_i``; fitness shaped into centred ranks r; the gradient
estimate is ``g = 1/m Σ_k r_k ε_k`` over all m samples (with ε of a mirrored sample
negated), i.e. their ``Σ_i (r⁺_i − r⁻_i) ε_i / m``. Adam ascends ``g − wd·θ`` (their
``optimizer.update(−g + l2coeff·θ)``): with ``t`` the generation + 1,

    m ← β₁m + (1−β₁)g̃,  v ← β₂v + (1−β₂)g̃²,  θ ← θ + lr·√(1−β₂ᵗ)/(1−β₁ᵗ) · m/(√v + ε)

σ is fixed (``sigma_decay`` < 1 shrinks it each generation down to ``sigma_min``).
Salimans et al. used lr 0.01, σ 0.02 and wd 0.005 on MuJoCo with normalised
observations, small initial weights and populations of thousands. Our Hebbian genome
has coefficients of order 1 (θ₀ ~ N(0, I) as ES2), so σ defaults to ES2's 0.1, and
weight decay to 0.001: at pop 100 a coordinate's gradient estimate is ~0.03 of noise
(≈ √(m/12)/m), Adam averages it to ~0.007, and 0.005·θ would be a steady pull of that
size towards θ = 0, where the rules are too small to keep the Ant standing (it falls
at step 20: a flat fitness landscape).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from wnchl.es.base import (
    Strategy,
    StrategyState,
    antithetic,
    centred_ranks,
    decayed_sigma,
    fraction,
    non_negative,
    popsize_at_least,
    positive,
)
from wnchl.seeding import STREAM_INIT, STREAM_NOISE, rng_for


@dataclass(frozen=True)
class OpenAIESState(StrategyState):
    theta: np.ndarray
    m: np.ndarray  # Adam's first moment
    v: np.ndarray  # Adam's second moment
    sigma: float


class OpenAIES(Strategy):
    """OpenAI-ES + Adam (maximising).

    Args:
        popsize: m, even (m/2 antithetic pairs).
        sigma: noise std σ (0.1).
        lr: Adam step size (0.01).
        weight_decay: L2 coefficient pulling θ to 0 (0.001; Salimans' ``l2coeff`` 0.005).
        beta1, beta2, eps: Adam's constants (0.9, 0.999, 1e-8).
        sigma_decay, sigma_min: optional σ schedule (1.0 = fixed, as Salimans).
        init_std: θ₀ ~ N(0, init_std²·I) (1.0).
    """

    START_FIELD = "theta"

    name = "openai-es"

    def __init__(
        self,
        popsize: int = 100,
        sigma: float = 0.1,
        lr: float = 0.01,
        weight_decay: float = 0.001,
        beta1: float = 0.9,
        beta2: float = 0.999,
        eps: float = 1e-8,
        sigma_decay: float = 1.0,
        sigma_min: float = 0.0,
        init_std: float = 1.0,
    ) -> None:
        self.popsize = popsize_at_least("pop", popsize, 2, even=True)
        self.sigma = positive("sigma", sigma)
        self.lr = positive("lr", lr)
        self.weight_decay = non_negative("weight_decay", weight_decay)
        self.beta1 = fraction("beta1", beta1)
        self.beta2 = fraction("beta2", beta2)
        self.eps = positive("eps", eps)
        self.sigma_decay = positive("sigma_decay", sigma_decay)
        self.sigma_min = non_negative("sigma_min", sigma_min)
        self.init_std = non_negative("init_std", init_std)

    def init(self, seed: int, dim: int) -> OpenAIESState:
        theta = self.init_std * rng_for(seed, STREAM_INIT, 0).standard_normal(dim)
        return OpenAIESState(
            seed=int(seed),
            generation=0,
            dim=int(dim),
            theta=theta,
            m=np.zeros(dim),
            v=np.zeros(dim),
            sigma=self.sigma,
        )

    def noise(self, state: OpenAIESState) -> np.ndarray:
        half = rng_for(state.seed, STREAM_NOISE, state.generation).standard_normal(
            (self.popsize // 2, state.dim)
        )
        return antithetic(half)

    def ask(self, state: OpenAIESState) -> tuple[np.ndarray, OpenAIESState]:
        return state.theta + state.sigma * self.noise(state), state

    def update(
        self, state: OpenAIESState, population: np.ndarray, f: np.ndarray
    ) -> tuple[OpenAIESState, dict[str, float]]:
        eps = self.noise(state)
        if population.shape != eps.shape:
            raise ValueError(f"tell: expected population {eps.shape}, got {population.shape}")
        g = eps.T @ centred_ranks(f) / self.popsize - self.weight_decay * state.theta
        t = state.generation + 1
        m = self.beta1 * state.m + (1 - self.beta1) * g
        v = self.beta2 * state.v + (1 - self.beta2) * (g * g)
        a = self.lr * np.sqrt(1 - self.beta2**t) / (1 - self.beta1**t)
        step = a * m / (np.sqrt(v) + self.eps)
        sigma = decayed_sigma(state.sigma, self.sigma_decay, self.sigma_min)
        new = replace(state, theta=state.theta + step, m=m, v=v, sigma=sigma)
        return new, {"sigma": state.sigma, "step": float(np.sqrt(step @ step))}

    def recommended(self, state: OpenAIESState) -> np.ndarray:
        return state.theta
