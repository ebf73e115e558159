"""WNcHL: weightless NcHL. No weight is stored; the window of the last M_w
activation vectors is all the state.

The effective weights are ``Wᵗ = Σ_k ΔW(aᵗ⁻ᵏ)`` and ``2ΔW(a) = U Vᵀ`` with
``U = p ⊗ Kp + K0`` (n_in × 8) and ``V = q ⊗ Lq + L0`` (n_out × 8) built from the
pre activations p and post activations q of one window slot (MODELS.md, the
low-rank identity). So ``x·W = ½ Σ_k (x·U_k) V_kᵀ``: with every slot's U_k and
V_k side by side as ``n × 8M_w`` blocks this is two skinny matrix-vector
products per layer, O(M_w (n_in + n_out)), and no n_in × n_out array is ever
formed. The blocks are a cache derived from the window, filled once per step
when an activation vector enters; an empty slot has zero blocks and adds
nothing, so the first step sees W⁰ = 0. The generated C keeps only the window
(the minimal memory) and forms the same products on the fly.
"""

from __future__ import annotations

import numpy as np

from wnchl.errors import WnchlError
from wnchl.models.base import U_VARYING, V_VARYING, PlasticBase, role_coefficients


class WNcHL(PlasticBase):
    model = "wnchl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        *,
        mw: int,
        input_activation: str = "tanh",
        dtype: object = np.float64,
        batched: bool = False,
        activation_dtype: str = "float",
    ) -> None:
        super().__init__(
            sizes, rules, input_activation=input_activation, dtype=dtype, batched=batched,
            activation_dtype=activation_dtype,
        )
        if int(mw) != mw or mw < 1:
            raise WnchlError(f"WNcHL needs a window M_w >= 1, got {mw!r}")
        self.mw = int(mw)
        p = self.population
        # Per layer: the activation-dependent factors (P, 4, n) and the constant rows.
        self._up, self._uc, self._vq, self._vc = [], [], [], []
        # Slot k owns rows 8k..8k+7 of both caches, so filling a slot is a contiguous write.
        self._ut: list[np.ndarray] = []  # per layer (P, 8·M_w, n_in): ½Uᵀ of every slot
        self._vt: list[np.ndarray] = []  # per layer (P, 8·M_w, n_out): Vᵀ of every slot
        for l in range(1, self.net.n_layers + 1):
            kp, k0, lq, l0 = (np.ascontiguousarray(c.transpose(0, 2, 1))
                              for c in role_coefficients(self.rules, self.net, l))
            self._up.append(0.5 * kp[:, U_VARYING])
            self._uc.append(0.5 * k0)
            self._vq.append(np.ascontiguousarray(lq[:, V_VARYING]))
            self._vc.append(l0)
            n_in, n_out = self.net.sizes[l - 1], self.net.sizes[l]
            self._ut.append(np.zeros((p, 8 * self.mw, n_in), dtype=self.dtype))
            self._vt.append(np.zeros((p, 8 * self.mw, n_out), dtype=self.dtype))
        # The window itself: window[:, slot] = all N activations of one past step.
        self.window = np.zeros((p, self.mw, self.net.n_neurons), dtype=self.dtype)
        # 2-D views of controller 0, for the single-controller fast path.
        self._one = [
            (self._ut[l][0], self._vt[l][0], self._up[l][0], self._vq[l][0],
             self._uc[l][0], self._vc[l][0])
            for l in range(self.net.n_layers)
        ]
        self.reset()

    def reset(self) -> None:
        self.window[...] = 0
        for ut, vt in zip(self._ut, self._vt, strict=True):
            ut[...] = 0
            vt[...] = 0
        self.filled = 0  # K = min(t, M_w): only steps that happened count
        self.head = 0  # next slot to overwrite (the sum over slots is order-free)
        self._acts, self._pre = [], []

    def _has_single_path(self) -> bool:
        return True

    def _step1(self, a0: np.ndarray) -> np.ndarray:
        acts = [a0]
        pres: list[np.ndarray | None] = [None]
        for ut, vt, *_ in self._one:
            z = (ut @ acts[-1]) @ vt
            pres.append(z)
            acts.append(self._act(z))
        r = 8 * self.head
        first_use = self.filled < self.mw
        for l, (ut, vt, up, vq, uc, vc) in enumerate(self._one):
            if first_use:
                ut[r : r + 8] = uc
                vt[r : r + 8] = vc
            np.multiply(acts[l], up, out=ut[r : r + 4])
            np.multiply(acts[l + 1], vq, out=vt[r + 2 : r + 6])
        np.concatenate(acts, out=self.window[0, self.head])
        self.head = (self.head + 1) % self.mw
        self.filled = min(self.filled + 1, self.mw)
        self._acts, self._pre = acts, pres
        return acts[-1]

    def _step(self, a0: np.ndarray) -> np.ndarray:
        acts = [a0]
        pres: list[np.ndarray | None] = [None]
        for ut, vt in zip(self._ut, self._vt, strict=True):
            s = np.matmul(ut, acts[-1][:, :, None])  # (P, 8·M_w, 1): x·U_k for every slot
            z = np.matmul(s.transpose(0, 2, 1), vt)[:, 0, :]
            pres.append(z)
            acts.append(self._act(z))
        # aᵗ enters the window: overwrite the oldest slot and its U/V blocks.
        k = self.head
        for l, (ut, vt) in enumerate(zip(self._ut, self._vt, strict=True)):
            ub, vb = ut[:, 8 * k : 8 * k + 8], vt[:, 8 * k : 8 * k + 8]
            if self.filled < self.mw:  # first use of this slot: its constant rows
                ub[...] = self._uc[l]
                vb[...] = self._vc[l]
            np.multiply(acts[l][:, None, :], self._up[l], out=ub[:, U_VARYING])
            np.multiply(acts[l + 1][:, None, :], self._vq[l], out=vb[:, V_VARYING])
        np.concatenate(acts, axis=1, out=self.window[:, k])
        self.head = (k + 1) % self.mw
        self.filled = min(self.filled + 1, self.mw)
        self._acts, self._pre = acts, pres
        return acts[-1]
