"""CMA-ES over explicit arrays: full covariance, or separable (diagonal, sep-CMA-ES).

The full variant is the algorithm of Hansen's tutorial ("The CMA Evolution Strategy:
A Tutorial", 2016) exactly as ``cma.purecma`` implements it: positive recombination
weights ``ln(λ/2 + ½) − ln i`` over the μ = λ/2 best, cumulative step-size
adaptation with the ``‖p_σ‖²/N`` test, rank-one + rank-μ covariance updates with the
``h_σ`` stall, and the eigendecomposition postponed by ``0.5·λ/(N·(c₁+c_μ))``
evaluations (done at the end of the ``tell`` that crosses the gap; purecma does it
at the start of the next ``ask``, the same point in the sequence). The test suite
checks it against purecma step by step.

The separable variant (Ros & Hansen 2008) keeps only the diagonal of C, so a step
costs O(λN) instead of O(N²)-O(N³) and the state is a few vectors: the one to use
for genomes of a thousand or more (NcHL on the Ant: 1104 and 2064). Its covariance
learning rates c₁ and c_μ are multiplied by (N + 2)/3, as in the paper.

The state is a value (frozen dataclass of arrays); maximising: fitness is negated
where the tutorial minimises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from wnchl.es.base import Strategy, StrategyState, non_negative, popsize_at_least, positive
from wnchl.seeding import STREAM_INIT, STREAM_NOISE, rng_for


@dataclass(frozen=True)
class CMAState(StrategyState):
    """Full CMA-ES: C = B·diag(eigvals)·Bᵀ, decomposed at evaluation ``eig_eval``."""

    mean: np.ndarray
    sigma: float
    ps: np.ndarray  # evolution path of σ
    pc: np.ndarray  # evolution path of C
    C: np.ndarray  # (N, N)
    B: np.ndarray  # (N, N) eigenvectors (columns) of C at the last decomposition
    eigvals: np.ndarray  # (N,) their eigenvalues
    eig_eval: int  # evaluations counted when C was last decomposed

    MATRICES = ("C", "B")


@dataclass(frozen=True)
class SepCMAState(StrategyState):
    """Separable CMA-ES: C = diag(diag_c)."""

    mean: np.ndarray
    sigma: float
    ps: np.ndarray
    pc: np.ndarray
    diag_c: np.ndarray


@dataclass(frozen=True)
class CMAParams:
    """The static strategy parameters of the tutorial for dimension N and popsize λ."""

    lam: int
    mu: int
    weights: np.ndarray  # (μ,), sum 1
    mueff: float
    cc: float
    cs: float
    c1: float
    cmu: float
    damps: float
    lazy_gap_evals: float

    @classmethod
    def make(cls, n: int, lam: int, *, separable: bool) -> CMAParams:
        mu = lam // 2
        w = np.array([math.log(lam / 2 + 0.5) - math.log(i + 1) for i in range(mu)])
        w = w / w.sum()
        mueff = float(w.sum() ** 2 / (w**2).sum())
        cc = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
        cs = (mueff + 2) / (n + mueff + 5)
        c1 = 2 / ((n + 1.3) ** 2 + mueff)
        cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
        if separable:  # Ros & Hansen (2008): a diagonal C can learn (N + 2)/3 times faster
            c1 *= (n + 2) / 3
            cmu = min(1 - c1, cmu * (n + 2) / 3)
        damps = 2 * mueff / lam + 0.3 + cs
        lazy = 0.5 * n * lam * (c1 + cmu) ** -1 / n**2
        return cls(lam, mu, w, mueff, cc, cs, c1, cmu, damps, lazy)


def default_popsize(dim: int) -> int:
    """The tutorial's λ = 4 + ⌊3 ln N⌋."""
    return 4 + int(3 * math.log(max(dim, 1)))


class CMAES(Strategy):
    """CMA-ES (maximising). Args: popsize (default 4 + ⌊3 ln D⌋, resolved from ``dim``
    or at :meth:`init`), σ₀, ``separable`` for sep-CMA-ES; the start mean is drawn
    ``N(0, init_std²·I)`` if ``init_std`` > 0, else ``U(-r, r)`` with ``r = init_range``
    (both 0: the origin)."""

    START_FIELD = "mean"

    name = "cmaes"

    def __init__(
        self,
        popsize: int | None = None,
        sigma: float = 0.35,
        separable: bool = False,
        init_range: float = 0.0,
        init_std: float = 0.0,
        dim: int | None = None,
    ) -> None:
        # 0 until resolved: from ``dim`` here, or from the genome size at init().
        self.popsize = 0 if popsize is None else popsize_at_least("pop", popsize, 2)
        if not self.popsize and dim is not None:
            self.popsize = default_popsize(dim)
        self.sigma = positive("sigma", sigma)
        self.separable = bool(separable)
        self.init_range = non_negative("init_range", init_range)
        self.init_std = non_negative("init_std", init_std)
        self.name = "sep-cmaes" if separable else "cmaes"
        self._params: dict[int, CMAParams] = {}

    def params(self, dim: int) -> CMAParams:
        if dim not in self._params:
            lam = self.popsize or default_popsize(dim)
            self._params[dim] = CMAParams.make(dim, lam, separable=self.separable)
        return self._params[dim]

    def init(self, seed: int, dim: int) -> CMAState | SepCMAState:
        if not self.popsize:
            self.popsize = default_popsize(dim)
        if self.init_std > 0:
            x0 = self.init_std * rng_for(seed, STREAM_INIT, 0).standard_normal(dim)
        elif self.init_range > 0:
            r = self.init_range
            x0 = rng_for(seed, STREAM_INIT, 0).uniform(-r, r, dim)
        else:
            x0 = np.zeros(dim)
        z = np.zeros(dim)
        if self.separable:
            return SepCMAState(int(seed), 0, int(dim), x0, self.sigma, z, z, np.ones(dim))
        return CMAState(
            seed=int(seed),
            generation=0,
            dim=int(dim),
            mean=x0,
            sigma=self.sigma,
            ps=z,
            pc=z,
            C=np.eye(dim),
            B=np.eye(dim),
            eigvals=np.ones(dim),
            eig_eval=0,
        )

    def ask(self, state: CMAState | SepCMAState) -> tuple[np.ndarray, CMAState | SepCMAState]:
        lam = self.params(state.dim).lam
        z = rng_for(state.seed, STREAM_NOISE, state.generation).standard_normal((lam, state.dim))
        if isinstance(state, SepCMAState):
            y = z * np.sqrt(state.diag_c)
        else:
            y = (z * np.sqrt(state.eigvals)) @ state.B.T  # rows B·D·z
        return state.mean[None, :] + state.sigma * y, state

    def update(
        self, state: CMAState | SepCMAState, population: np.ndarray, f: np.ndarray
    ) -> tuple[CMAState | SepCMAState, dict[str, float]]:
        par = self.params(state.dim)
        n = state.dim
        if population.shape != (par.lam, n):
            raise ValueError(f"tell: expected population {(par.lam, n)}, got {population.shape}")
        counteval = (state.generation + 1) * par.lam
        sigma = state.sigma
        # Best first (the tutorial sorts ascending objective = descending fitness).
        order = np.argsort(-f, kind="stable")
        best = population[order[: par.mu]]
        xold = state.mean
        mean = par.weights @ best
        y = mean - xold
        if isinstance(state, SepCMAState):
            z = y / np.sqrt(state.diag_c)
        else:
            z = state.B @ ((state.B.T @ y) / np.sqrt(state.eigvals))  # C^(-1/2)·y
        ps = (1 - par.cs) * state.ps + math.sqrt(par.cs * (2 - par.cs) * par.mueff) / sigma * z
        sum_sq_ps = float(ps @ ps)
        hsig = float(
            sum_sq_ps / n / (1 - (1 - par.cs) ** (2 * counteval / par.lam)) < 2 + 4.0 / (n + 1)
        )
        pc = (1 - par.cc) * state.pc + math.sqrt(par.cc * (2 - par.cc) * par.mueff) / sigma * (
            hsig * y
        )
        c1a = par.c1 * (1 - (1 - hsig**2) * par.cc * (2 - par.cc))
        dx = (best - xold) / sigma  # (μ, N)
        decay = 1 - c1a - par.cmu * float(par.weights.sum())
        new_sigma = sigma * math.exp(min(1.0, par.cs / par.damps * (sum_sq_ps / n - 1) / 2))
        metrics = {"sigma": sigma}
        if isinstance(state, SepCMAState):
            diag_c = decay * state.diag_c + par.c1 * pc**2 + par.cmu * (par.weights @ dx**2)
            sep = replace(state, mean=mean, sigma=new_sigma, ps=ps, pc=pc, diag_c=diag_c)
            return sep, metrics
        C = decay * state.C + par.c1 * np.outer(pc, pc) + par.cmu * (dx.T * par.weights) @ dx
        full = replace(state, mean=mean, sigma=new_sigma, ps=ps, pc=pc, C=C)
        if counteval > state.eig_eval + par.lazy_gap_evals:
            C = (C + C.T) / 2
            eigvals, B = np.linalg.eigh(C)
            # C stays positive definite in exact arithmetic; guard against rounding.
            eigvals = np.maximum(eigvals, eigvals.max() * 1e-14)
            full = replace(full, C=C, B=B, eigvals=eigvals, eig_eval=counteval)
        return full, metrics

    def recommended(self, state: CMAState | SepCMAState) -> np.ndarray:
        return state.mean
