"""NcHL: one ABCD rule per neuron, weights stored and updated every step."""

from __future__ import annotations

import numpy as np
from scipy.linalg import blas

from wnchl.models.base import PlasticBase, role_coefficients, vecmat


def initial_weights(sizes: tuple[int, ...], w0: str, seed: int) -> list[np.ndarray]:
    """W⁰ per layer: zeros, or U(-0.1, 0.1) drawn layer by layer from ``seed``."""
    shapes = list(zip(sizes[:-1], sizes[1:], strict=True))
    if w0 == "zeros":
        return [np.zeros(s) for s in shapes]
    rng = np.random.default_rng(seed)
    return [rng.uniform(-0.1, 0.1, size=s) for s in shapes]


class NcHL(PlasticBase):
    """Neuron-centric Hebbian controller (MODELS.md).

    ``Δw_ij = ½(η_i + η_j)(A_i a_i + B_j a_j + C_i C_j a_i a_j + D_i D_j)``, applied
    after the forward pass with this step's activations. The update of a layer is
    one rank-8 product accumulated in place, ``W += ½ U Vᵀ``, by BLAS gemm with
    β = 1: no W-sized temporary, half the memory traffic of product-then-add.
    Each controller's W is stored Fortran-ordered so gemm can write into it.
    """

    model = "nchl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        *,
        w0: str = "zeros",
        seed: int = 0,
        input_activation: str = "tanh",
        dtype: object = np.float64,
        batched: bool = False,
    ) -> None:
        super().__init__(
            sizes, rules, input_activation=input_activation, dtype=dtype, batched=batched
        )
        self.w0 = w0
        self.seed = seed
        self._w0 = [w.astype(self.dtype) for w in initial_weights(self.net.sizes, w0, seed)]
        # ½ is folded into the pre-side factors once, so the update is a single matmul.
        self._coef = []
        for l in range(1, self.net.n_layers + 1):
            kp, k0, lq, l0 = role_coefficients(self.rules, self.net, l)
            self._coef.append((0.5 * kp, 0.5 * k0, lq, l0))
        p = self.population
        # (P, n_in, n_out) views whose per-controller slices are Fortran-contiguous.
        self.weights = [
            np.empty((p, w.shape[1], w.shape[0]), dtype=self.dtype).transpose(0, 2, 1)
            for w in self._w0
        ]
        self._gemm = blas.sgemm if self.dtype == np.float32 else blas.dgemm
        self.reset()

    def reset(self) -> None:
        for w, w0 in zip(self.weights, self._w0, strict=True):
            w[...] = w0
        self._acts, self._pre = [], []

    def _step(self, a0: np.ndarray) -> np.ndarray:
        acts = [a0]
        pres: list[np.ndarray | None] = [None]
        for w in self.weights:
            z = vecmat(acts[-1], w)
            pres.append(z)
            acts.append(np.tanh(z))
        gemm = self._gemm
        for l, w in enumerate(self.weights):
            kp, k0, lq, l0 = self._coef[l]
            u = acts[l][:, :, None] * kp + k0  # (P, n_in, 8), C order = Fortran (8, n_in)
            v = acts[l + 1][:, :, None] * lq + l0
            for i in range(self.population):
                # W_i ← (Uᵀ)ᵀ(Vᵀ) + W_i, all operands passed without copies.
                gemm(1.0, u[i].T, v[i].T, beta=1.0, c=w[i], trans_a=True, overwrite_c=True)
        self._acts, self._pre = acts, pres
        return acts[-1]
