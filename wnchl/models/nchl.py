"""NcHL: one ABCD rule per neuron, weights stored and updated every step."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.linalg import blas

from wnchl.errors import WnchlError
from wnchl.models import nchl_fold
from wnchl.models.base import PlasticBase, vecmat
from wnchl.models.nchl_update import NetUpdate
from wnchl.models.options import DEFAULT_OPTIONS, ControllerOptions

# When a batch folds its deferred updates in without the C fold (nchl_fold.py): layers
# with at most this many weights use numpy's batched matmul (product into a buffer, then
# add), larger ones one in-place gemm per controller (half the memory traffic, but a
# Python loop over the batch).
SMALL_LAYER = 16384


def initial_weights(sizes: tuple[int, ...], w0: str, seed: int) -> list[np.ndarray]:
    """W⁰ per layer: zeros, or U(-0.1, 0.1) drawn layer by layer from ``seed``."""
    shapes = list(zip(sizes[:-1], sizes[1:], strict=True))
    if w0 == "zeros":
        return [np.zeros(s) for s in shapes]
    rng = np.random.default_rng(seed)
    return [rng.uniform(-0.1, 0.1, size=s) for s in shapes]


class NcHL(PlasticBase):
    """Neuron-centric Hebbian controller (docs/models.md).

    ``Δw_ij = ½(η_i + η_j)(A_i a_i + B_j a_j + C_i C_j a_i a_j + D_i D_j)``, applied
    after the forward pass with this step's activations. A single controller updates
    each layer by the export's own C loop (:mod:`wnchl.models.nchl_update`, or numpy with
    the same bits), synapse by synapse: the same update as the generated C, whatever the
    CPU. (A rank-8 BLAS product, ``W += ½ U Vᵀ``, did it until 2026-12-24: its rounding
    followed the BLAS kernel, and on an AVX2 EPYC it was 10x slower than sgemm.)

    Batched, the weights of 40 controllers no longer fit in cache and the update is
    bound by memory traffic, so the updates of F steps are deferred and folded in at
    once. Their sum stays low-rank and compact: of the 8 column pairs of ``U Vᵀ`` only the
    C pair has both sides varying with the activations; the A pair has a constant V side
    and the B and D pairs a constant U side, so over F steps they add up to one pair each
    with the running sum of the activations. The pending sum is rank 6 + 2F (not 8F):
    the forward pass adds its contribution ``½(x·U)Vᵀ`` (as WNcHL does), and every F steps
    one rank-(6 + 2F) product per controller folds it into W. Same mathematics, rounding
    differs by ~1e-16 relative. The fold runs in C (:mod:`wnchl.models.nchl_fold`, every
    sum in a fixed order) on W or Wᵀ, whichever has the longer rows; without a compiler,
    with numpy's products. ``flush_every`` sets F (default 1 for a single controller,
    8 for any batch, whatever its size: a member's arithmetic never depends on the batch
    or on the other members). Reading ``weights`` folds pending updates first.
    """

    model = "nchl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions = DEFAULT_OPTIONS,
        *,
        batched: bool = False,
        flush_every: int | None = None,
    ) -> None:
        super().__init__(sizes, rules, options, batched=batched)
        self.w0, self.seed = options.w0, options.seed
        w0s = initial_weights(self.net.sizes, self.w0, self.seed)
        self._w0 = [w.astype(self.dtype) for w in w0s]
        if flush_every is None:
            flush_every = 8 if batched else 1
        if isinstance(flush_every, bool) or int(flush_every) != flush_every or flush_every < 1:
            raise WnchlError(f"flush_every must be a positive integer, got {flush_every!r}")
        self.flush_every = int(flush_every)
        p = self.population
        self._gemm = blas.sgemm if self.dtype == np.float32 else blas.dgemm
        if self._flat:
            # C order (synapse i·n_out + j, as the export): the update loop streams rows.
            self._w = [np.empty((p, *w.shape), dtype=self.dtype) for w in self._w0]
            self._init_single()
        else:
            # (P, n_in, n_out) views. The C fold adds into rows: W's when n_out >= n_in,
            # else Wᵀ's (stored C-ordered). numpy's fold runs gemm into per-controller slices,
            # which must then be Fortran-contiguous (scipy would silently copy otherwise).
            self._fold_lib = nchl_fold.load()
            self._w = [
                np.empty((p, *w.shape), dtype=self.dtype)
                if self._fold_lib is not None and w.shape[1] >= w.shape[0]
                else np.empty((p, w.shape[1], w.shape[0]), dtype=self.dtype).transpose(0, 2, 1)
                for w in self._w0
            ]
            self._init_deferred()
        self.reset()

    def _has_single_path(self) -> bool:
        return self.flush_every == 1

    @property
    def weights(self) -> list[np.ndarray]:
        """Current weights per layer ((n_in, n_out), or (P, n_in, n_out) batched)."""
        self.flush()
        return self._w if self.batched else [w[0] for w in self._w]

    def _reset(self) -> None:
        for w, w0 in zip(self._w, self._w0, strict=True):
            w[...] = w0
        self._pending = 0  # steps whose updates are held in the deferred factors
        if not self._flat:
            self._sum[...] = 0
        self._acts, self._pre = [], []

    # --- single controller: the export's update loop per layer ----------------------
    def _init_single(self) -> None:
        cols = tuple(np.ascontiguousarray(self.rules[0, :, k], dtype=self.dtype) for k in range(5))
        self._one = [w[0] for w in self._w]
        self._update = NetUpdate(self._one, cols, self.net.neuron_offsets)

    def _step1(self, a0: np.ndarray) -> np.ndarray:
        # One fresh buffer of every neuron's activation per step (the update reads them
        # by neuron index); the layer lists are views of it, kept by whoever reads them.
        off = self.net.neuron_offsets
        a = np.empty(self.net.n_neurons, dtype=self.dtype)
        a[: off[1]] = a0
        acts = [a[: off[1]]]
        pres: list[np.ndarray | None] = [None]
        for l, w in enumerate(self._one, start=1):
            z = acts[-1] @ w
            pres.append(z)
            y = a[off[l] : off[l + 1]]
            y[...] = self._act(z)
            acts.append(y)
        self._update(a)
        self._acts, self._pre = acts, pres
        return acts[-1]

    # --- batches: compact deferred updates --------------------------------------------
    def _init_deferred(self) -> None:
        net, p, dt, f = self.net, self.population, self.dtype, self.flush_every
        n0 = net.sizes[0]
        n_pre, n_post = net.n_neurons - net.sizes[-1], net.n_neurons - n0
        e, a, b, c, d = (self.rules[..., i] for i in range(5))  # (P, N) each
        one, half = np.ones_like(e), dt.type(0.5)

        def rows(*vs: np.ndarray, cols: slice) -> np.ndarray:
            return np.ascontiguousarray(np.stack(vs, axis=1)[:, :, cols], dtype=dt)

        pre, post = slice(0, n_pre), slice(n0, None)
        # Network-wide factors (columns = pre neurons in UT, post neurons in VT), rows:
        #   UT = ½[ηA∘S, A∘S, η, 1, ηD, D, (ηC∘a_t, C∘a_t) for each pending step t]
        #   VT =  [1, η, B∘S, ηB∘S, n·D, n·ηD, (C∘a_t, ηC∘a_t) for each pending step t]
        # with S the sum of the pending steps' activations and n their number, so that
        # ½ Σ_t U_t V_tᵀ = UTᵀ VT over the first 6 + 2n rows. VT's D rows hold D, ηD: the
        # forward pass scales its two D sums by n instead (two numbers per controller, not
        # two rows rewritten every step), and a fold scales the rows for its product.
        r = 6 + 2 * f
        self._ut = np.zeros((p, r, n_pre), dtype=dt)
        self._vt = np.zeros((p, r, n_post), dtype=dt)
        self._ut[:, 2:6] = rows(e, one, e * d, d, cols=pre) * half
        self._vt[:, 0:2] = rows(one, e, cols=post)
        self._ua = rows(e * a, a, cols=pre) * half  # times S -> UT rows 0-1
        self._vb = rows(b, e * b, cols=post)  # times S -> VT rows 2-3
        self._vd = rows(d, e * d, cols=post)  # times n -> VT rows 4-5
        self._vt[:, 4:6] = self._vd
        self._uc = rows(e * c, c, cols=pre) * half  # times a_t -> UT rows 6+2t, 7+2t
        self._vc = rows(c, e * c, cols=post)  # times a_t -> VT rows 6+2t, 7+2t
        self._sum = np.zeros((p, net.n_neurons), dtype=dt)  # S
        self._a = np.zeros((p, net.n_neurons), dtype=dt)  # this step's activations
        off = net.neuron_offsets
        self._layers = []  # per layer: neuron slice, UT / VT column views, its fold
        for l, w in enumerate(self._w, start=1):
            ut = self._ut[:, :, off[l - 1] : off[l]]
            vt = self._vt[:, :, off[l] - n0 : off[l + 1] - n0]
            fold: Any
            if self._fold_lib is None:  # numpy: a Wᵀ increment buffer for small layers
                fold = (
                    np.empty((p, w.shape[2], w.shape[1]), dt) if w[0].size <= SMALL_LAYER else None
                )
            elif w.flags.c_contiguous:
                fold = nchl_fold.LayerFold(self._fold_lib, w, ut, vt)  # W's rows
            else:
                fold = nchl_fold.LayerFold(self._fold_lib, w.transpose(0, 2, 1), vt, ut)
            self._layers.append((slice(off[l], off[l + 1]), ut, vt, fold))

    def flush(self) -> None:
        """Fold the deferred updates into the weights."""
        if self._pending == 0 or self._flat:
            return
        k = 6 + 2 * self._pending
        gemm = self._gemm
        np.multiply(self._vd, self.dtype.type(self._pending), out=self._vt[:, 4:6])
        for w, (_, ut, vt, fold) in zip(self._w, self._layers, strict=True):
            if isinstance(fold, nchl_fold.LayerFold):
                fold(k)
                continue
            ut, vt, dwt = ut[:, :k], vt[:, :k], fold
            if dwt is not None:
                # Work on Wᵀ, whose storage is C-ordered, so the product and the add both
                # run over contiguous memory: Wᵀ += VT (½UT)ᵀ.
                np.matmul(vt.transpose(0, 2, 1), ut, out=dwt)
                wt = w.transpose(0, 2, 1)
                wt += dwt
                continue
            for i in range(self.population):
                # W_i ← UTᵀ VT + W_i, written in place: w[i] is Fortran-contiguous.
                gemm(1.0, ut[i].T, vt[i].T, beta=1.0, c=w[i], trans_b=True, overwrite_c=True)
        self._vt[:, 4:6] = self._vd
        self._pending = 0
        self._sum[...] = 0

    def _step(self, a0: np.ndarray) -> np.ndarray:
        a = self._a
        n0 = self.n_in
        a[:, :n0] = a0
        acts = [a[:, :n0]]
        pres: list[np.ndarray | None] = [None]
        k = 6 + 2 * self._pending if self._pending else 0
        n = self.dtype.type(self._pending)
        for w, (cur, ut, vt, _) in zip(self._w, self._layers, strict=True):
            x = acts[-1]
            z = vecmat(x, w)
            if k:
                s = np.matmul(ut[:, :k], x[:, :, None])  # (P, k, 1)
                s[:, 4:6] *= n  # the D pair, once per pending step
                z += np.matmul(s.transpose(0, 2, 1), vt[:, :k])[:, 0, :]
            pres.append(z)
            y = a[:, cur]
            np.tanh(z, out=y)
            if self.activation_dtype != "float":
                y[...] = self._act(z)
            acts.append(y)
        # This step joins the pending factors.
        t = self._pending
        n_pre = self._ut.shape[2]
        self._sum += a
        np.multiply(self._ua, self._sum[:, None, :n_pre], out=self._ut[:, 0:2])
        np.multiply(self._vb, self._sum[:, None, n0:], out=self._vt[:, 2:4])
        np.multiply(self._uc, a[:, None, :n_pre], out=self._ut[:, 6 + 2 * t : 8 + 2 * t])
        np.multiply(self._vc, a[:, None, n0:], out=self._vt[:, 6 + 2 * t : 8 + 2 * t])
        self._pending = t + 1
        if self._pending == self.flush_every:
            self.flush()
        self._acts, self._pre = acts, pres  # views of this step's buffer: copied when read
        return acts[-1].copy()

    @property
    def activations(self) -> list[np.ndarray]:
        """Post-activations of every layer at the last step (layer 0 = φ(obs))."""
        acts = super().activations
        return acts if self._flat else [a.copy() for a in acts]
