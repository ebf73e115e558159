"""WNcHL: weightless NcHL. No weight is stored; the window of the last M_w
activation vectors is all the state.

The effective weights are ``Wᵗ = Σ_k ΔW(aᵗ⁻ᵏ)`` over the K = min(t, M_w) filled slots,
and ``2ΔW(a) = U Vᵀ`` (docs/models.md, the low-rank form), so ``x·W`` is computed
without ever forming W. Three evaluations of the same sums, chosen by M_w and batching:

* **Window sums** (every batch; single controllers whose compact caches would take more
  than COMPACT_CACHE_MAX_BYTES). With x the current pre activations and p^k / q^k slot
  k's pre / post activations, the sums that involve ``A`` or ``B`` need the window only
  through its column sums ``P̄ = Σ_k a^k``, and only ``S_C^k = Σ_i η_i C_i x_i p_i^k``
  and ``T_C^k = Σ_i C_i x_i p_i^k`` need every slot: two skinny products per layer,
  ``(2 × n_in)·(n_in × K)`` then ``(2 × K)·(K × n_out)``, straight over the window. About
  ``2Σn_in + 2Σn_out`` multiply-adds per slot and no memory beyond the window itself, so
  the step cost grows linearly in M_w. A layer runs in C (wnchl_products.WindowLayer:
  each window row read once for both rows of a product, every sum in one fixed order, so
  the bits depend on no BLAS kernel; without a compiler numpy gives the same bits).
* **Compact caches** (single controllers, SLOT_CACHE_MAX_MW < M_w, within the cap). Same sums
  with each slot's C factors kept beside the window, ``C∘p^k`` on the pre side and
  ``½C∘q^k`` on the post side, and the A, B, D terms as three extra rows on either side,
  so that a layer is the pre sums ``S = (η∘x)·E``, ``T = x·E`` (every pre sum at once),
  ``z = S·V + η∘(T·V)`` and the tanh. The two products, ``P̄`` and the block sums run
  in C (wnchl_products.py: each table read once for both rows, every sum in a fixed
  order, so the bits depend on no BLAS kernel), for twice the window's memory.
* **Slot caches** (single controllers with a small window). Each slot's U and V blocks
  (8 columns each) are kept beside the window, filled once when the slot is written, so
  a layer is two matrix-vector products. Four times the arithmetic and ~16x the memory of
  the window, but the fewest numpy calls, which is what counts while everything is tiny.

The A and B terms read the window through ``P̄``, kept as sums of blocks of ~√M_w
slots: a step re-adds only the block of the slot it wrote, and ``P̄`` stays a function
of the window alone (a restored window gives bitwise the same steps).

Both equal the naive weight rebuild to rounding (tests/test_models.py). The generated C
keeps only the window and forms the structured sums on the fly.
"""

from __future__ import annotations

import math

import numpy as np

from wnchl.errors import WnchlError
from wnchl.limits import check_mw
from wnchl.models.base import U_VARYING, V_VARYING, PlasticBase, role_coefficients
from wnchl.models.options import DEFAULT_OPTIONS, ControllerOptions
from wnchl.models.wnchl_products import RowSums, WindowLayer
from wnchl.nets import Net

# Largest window a single controller evaluates with slot caches (where they and the
# compact caches cost the same on ant-high: the M_w sweep of bench/bench_scaling.py);
# larger ones use compact caches while these take at most COMPACT_CACHE_MAX_BYTES (twice
# the window's memory; M_w <= 2605 on ant-high float64). With their products in C they
# were 1.6-1.9x cheaper than window sums at every M_w measured past the old 2 MiB cap
# (400 ... 1000, AVX-512 EPYC, 2026-12-25; not measured beyond 1000): each reads as many
# bytes a step. Then window sums, as for every batch (no memory beyond the window).
SLOT_CACHE_MAX_MW = 10
COMPACT_CACHE_MAX_BYTES = 16 << 20


def compact_cache_bytes(net: Net, mw: int, itemsize: int) -> int:
    """Bytes of a single controller's compact caches (both tables) for a window of mw."""
    n_pre, n_post = net.n_neurons - net.sizes[-1], net.n_neurons - net.sizes[0]
    return (3 + mw) * (n_pre + n_post) * itemsize


def choose_form(net: Net, mw: int, batched: bool, itemsize: int) -> str:
    """Which evaluation of the window's sums a controller uses (same results to rounding)."""
    if batched:
        return "window"
    if mw <= SLOT_CACHE_MAX_MW:
        return "slot caches"
    if compact_cache_bytes(net, mw, itemsize) <= COMPACT_CACHE_MAX_BYTES:
        return "compact caches"
    return "window"


class WNcHL(PlasticBase):
    """Weightless NcHL with a window of ``mw`` past activation vectors (docs/models.md)."""

    model = "wnchl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions = DEFAULT_OPTIONS,
        *,
        mw: int,
        batched: bool = False,
    ) -> None:
        super().__init__(sizes, rules, options, batched=batched)
        self.mw = check_mw(mw, "WNcHL window M_w")
        self.form = choose_form(self.net, self.mw, batched, self.dtype.itemsize)
        # The window: window[:, slot] = all N activations of one past step, in ring order
        # (the sums are order-free); slots 0..filled-1 are the filled ones.
        self.window = np.zeros((self.population, self.mw, self.net.n_neurons), dtype=self.dtype)
        if self.form == "slot caches":
            self._init_slot_caches()
        else:
            self._init_blocks()
            if self.form == "window":
                self._init_window_sums()
            else:
                self._init_compact_caches()
        self.reset()

    def _reset(self) -> None:
        self.window[...] = 0
        self.filled = 0  # K = min(t, M_w): only steps that happened count
        self.head = 0  # next slot to overwrite
        self._last: int | None = None
        self._pre = []
        self._rebuild()

    def _rebuild(self) -> None:
        """Everything derived from the window (and K = filled), from the window."""
        if self.form == "slot caches":
            self._UT[...] = 0
            self._VT[...] = 0
            for k in range(self.filled):
                self._fill_slot_caches(k)
            return
        self._blocks[...] = 0
        for b in range(self._blocks.shape[1]):
            if self.form == "compact caches":  # in the order its steps sum them
                self._book.sum_block(b)
            else:
                self._sum_block(b * self._block)
        if self.form == "window":
            self._set_k()
            return
        self._E[:, 3:] = 0
        self._V[3:] = 0
        for k in range(self.filled):
            self._fill_compact_slot(k)
        self._set_k()

    @property
    def activations(self) -> list[np.ndarray]:
        """Post-activations of every layer at the last step (copies; layer 0 = φ(obs))."""
        if self._last is None:
            return []
        a = self.window[:, self._last].copy()
        if not self.batched:
            a = a[0]
        return [a[..., self.net.layer_slice(l)] for l in range(self.net.n_layers + 1)]

    def load_window(
        self, window: np.ndarray, *, head: int | None = None, filled: int | None = None
    ) -> None:
        """Set the plastic state: the window, (M_w, N) or (P, M_w, N) batched, and its ring
        position (``filled`` slots 0..filled-1 hold past steps, the next step overwrites
        slot ``head``; defaults: a full window, head 0). Everything derived from the window
        is rebuilt, so the next steps equal those of the controller the state came from.
        """
        w = np.asarray(window, dtype=self.dtype)
        want: tuple[int, ...] = (self.mw, self.net.n_neurons)
        if self.batched:
            want = (self.population, *want)
        if w.shape != want:
            raise WnchlError(f"window must have shape {want}, got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise WnchlError("window values must be finite")
        filled = self.mw if filled is None else filled
        if isinstance(filled, bool) or int(filled) != filled or not 0 <= filled <= self.mw:
            raise WnchlError(f"filled must be an integer in [0, {self.mw}], got {filled!r}")
        filled = int(filled)
        head = (filled % self.mw) if head is None else head
        # A partly filled ring has written slots 0..filled-1 and writes slot `filled` next.
        allowed = range(self.mw) if filled == self.mw else (filled,)
        if isinstance(head, bool) or head not in allowed:
            raise WnchlError(
                f"head must be the next slot to write ({filled} after {filled} steps, "
                f"any of 0..{self.mw - 1} once the window is full), got {head!r}"
            )
        self.window[...] = w.reshape(self.window.shape)
        self.window[:, filled:] = 0  # slots that hold no step
        self.filled, self.head = filled, int(head)
        self._last = (self.head - 1) % self.mw if filled else None
        self._pre = []
        self._rebuild()

    def _advance(self, k: int) -> None:
        """Slot k now holds this step's activations: move the ring on."""
        self._last = k
        self.head = (k + 1) % self.mw
        if self.form != "slot caches":
            self._sum_block(k)
        if self.filled < self.mw:
            self.filled += 1
            self._set_k()

    def _set_k(self) -> None:
        """The D terms count the filled slots: rescale their rows to K = filled."""
        k = self.dtype.type(self.filled)
        if self.form == "window":
            np.multiply(self._yd, k, out=self._cf[:, 8:10])
        elif self.form == "compact caches":
            np.multiply(self._v_d, k, out=self._V[1])

    # --- P̄ as block sums (window sums and compact caches) -------------------------------
    def _init_blocks(self) -> None:
        # Blocks of s ≈ √M_w consecutive slots; block b sums slots b·s .. b·s + s - 1.
        # Writing a slot re-sums its block (s rows), and P̄ is the sum of the blocks
        # (M_w / s rows): ~2√M_w rows read per step instead of M_w.
        p, m, n = self.population, self.mw, self.net.n_neurons
        s = max(1, math.isqrt(m))
        nb = -(-m // s)
        self._block = s
        self._blocks = np.zeros((p, nb, n), dtype=self.dtype)
        self._pbar = np.zeros((p, n), dtype=self.dtype)
        if self.form == "window":  # (the compact caches' StepBook sums its own)
            # In one fixed order (wnchl_products.RowSums: C, or numpy with the same bits).
            self._block_sums = [
                RowSums(self.window[:, lo : lo + s], self._blocks[:, b])
                for b, lo in enumerate(range(0, m, s))
            ]
            self._pbar_sum = RowSums(self._blocks, self._pbar)

    def _sum_block(self, k: int) -> None:
        """Re-sum the block of slot k (window sums; the compact caches sum theirs in C)."""
        assert self.form == "window"
        self._block_sums[k // self._block]()

    # --- window sums ---------------------------------------------------------------
    def _init_window_sums(self) -> None:
        net, p, dt = self.net, self.population, self.dtype
        e, a, b, c, d = (self.rules[..., i] for i in range(5))  # (P, N) each
        one, zero = np.ones_like(e), np.zeros_like(e)

        def rows(*vs: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.stack(vs, axis=1), dtype=dt)

        # One table of per-neuron coefficient rows, columns = neurons (P, 12, N):
        #   rows 0-5, read at a layer's pre neurons:  [η, 1, ηD, D, ηA∘P̄, A∘P̄], so that
        #       rows · x = [S_1, T_1, S_D, T_D, ΣS_A, ΣT_A]  (P̄ = the window's column sums)
        #   rows 6-11, read at its post neurons:  ½[B∘Q̄, ηB∘Q̄, K·D, K·ηD, 1, η]
        #       (Q̄ = P̄ at the post neurons), so that
        #       z = [those six sums] · rows 6-11 + ½C∘H_S + ½ηC∘H_T,
        #   with H_S = Σ_k S_C^k q^k, H_T = Σ_k T_C^k q^k over the slots.
        # Rows 4-7 are rewritten from P̄ by one multiply per step, rows 8-9 when K changes.
        half = 0.5 * one
        self._cf = rows(e, one, e * d, d, zero, zero, zero, zero, zero, zero, half, half * e)
        self._pab = rows(e * a, a, half * b, half * e * b)  # times P̄ -> rows 4-7
        self._yd = rows(half * d, half * e * d)  # times K -> rows 8-9
        self._pc = rows(e * c, c)  # [ηC, C]: x∘these against each slot gives S_C^k, T_C^k
        self._yc = rows(half * c, half * e * c)  # times [H_S, H_T]
        self._cur = np.zeros((p, net.n_neurons), dtype=dt)  # this step, until it enters
        off = net.neuron_offsets
        one_ = not self.batched
        # A layer is one fixed-order pass over the window (wnchl_products.WindowLayer: C,
        # or numpy with the same bits), into z; then tanh into this step's activations.
        self._layer_calls = []
        for l in range(1, net.n_layers + 1):
            pre, post = slice(off[l - 1], off[l]), slice(off[l], off[l + 1])
            call = WindowLayer(
                cur=self._cur,
                pc=self._pc,
                cf=self._cf,
                yc=self._yc,
                window=self.window,
                pre=pre,
                post=post,
                xc=np.empty((p, 2, pre.stop - pre.start), dtype=dt),
                g=np.empty((p, 2, self.mw), dtype=dt),
                h=np.empty((p, 2, post.stop - post.start), dtype=dt),
                n0=net.sizes[0],
            )
            dst = self._cur[0, post] if one_ else self._cur[:, post]
            self._layer_calls.append((call, dst))
        pbar = self._pbar[0] if one_ else self._pbar
        cf47 = self._cf[0, 4:8] if one_ else self._cf[:, 4:8]
        self._pbar_rows = (self._pab[0] if one_ else self._pab, pbar[..., None, :], cf47)

    def _step(self, a0: np.ndarray) -> np.ndarray:
        """Window sums, batched: a0 is (P, n_0), returns (P, n_L)."""
        return self._window_step(a0)

    def _window_step(self, a0: np.ndarray) -> np.ndarray:
        n0 = self.n_in
        one = not self.batched
        cur = self._cur[0] if one else self._cur
        cur[..., :n0] = a0
        pres: list[np.ndarray | None] = [None]
        if self.filled == 0:  # no past step: W⁰ = 0
            cur[..., n0:] = 0
            pres += [np.zeros(cur.shape[:-1] + (n,), self.dtype) for n in self.net.sizes[1:]]
        else:
            pab, pbar_b, cf47 = self._pbar_rows
            self._pbar_sum()
            np.multiply(pab, pbar_b, out=cf47)
            quantized = self.activation_dtype != "float"
            z_all = np.empty((self.population, self.net.n_neurons - n0), self.dtype)
            for call, dst in self._layer_calls:
                call(self.filled, z_all)
                z = z_all[0, call.zcols] if one else z_all[:, call.zcols]
                pres.append(z)
                np.tanh(z, out=dst)
                if quantized:
                    dst[...] = self._act(z)
        k = self.head
        self.window[:, k] = cur
        self._advance(k)
        self._pre = pres
        return cur[..., self.net.neuron_offsets[-2] :].copy()

    # --- slot caches (single controller, small window) ---------------------------------
    def _init_slot_caches(self) -> None:
        net = self.net
        n0, n_last = net.sizes[0], net.sizes[-1]
        self._n_pre = net.n_neurons - n_last  # neurons that are pre-synaptic somewhere
        # Network-wide caches: column c of UT is pre neuron c, column c of VT is post neuron
        # n_0 + c, so one multiply fills a window slot for every layer at once. Slot k owns
        # rows 8k..8k+7: ½Uᵀ in UT (8·M_w, N - n_L) and Vᵀ in VT (8·M_w, N - n_0).
        coefs = [
            tuple(
                np.ascontiguousarray(c.transpose(0, 2, 1))
                for c in role_coefficients(self.rules, net, l)
            )
            for l in range(1, net.n_layers + 1)
        ]
        self._up = np.concatenate([0.5 * c[0][:, U_VARYING] for c in coefs], axis=2)[0]
        self._uc = np.concatenate([0.5 * c[1] for c in coefs], axis=2)[0]
        self._vq = np.concatenate([c[2][:, V_VARYING] for c in coefs], axis=2)[0]
        self._vc = np.concatenate([c[3] for c in coefs], axis=2)[0]
        self._UT = np.zeros((8 * self.mw, net.n_neurons - n_last), dtype=self.dtype)
        self._VT = np.zeros((8 * self.mw, net.n_neurons - n0), dtype=self.dtype)
        off = net.neuron_offsets
        layers = [  # per weight layer: (pre columns of UT, post columns of VT, neurons)
            (slice(off[l - 1], off[l]), slice(off[l] - n0, off[l + 1] - n0), net.layer_slice(l))
            for l in range(1, net.n_layers + 1)
        ]
        # The current step is computed straight into the slot it will occupy (the oldest
        # one, whose contents no longer count once its U/V blocks are replaced after the
        # forward pass). Every view the step needs, made once per window slot.
        ut, vt = self._UT, self._VT
        self._views1 = []
        for k in range(self.mw):
            a = self.window[0, k]
            self._views1.append(
                (
                    a,
                    [(ut[:, pre], a[pre], vt[:, post], a[cur]) for pre, post, cur in layers],
                    a[net.layer_slice(net.n_layers)],
                    (ut[8 * k : 8 * k + 4], a[: self._n_pre], self._up),
                    (vt[8 * k + 2 : 8 * k + 6], a[n0:], self._vq),
                )
            )

    def _fill_slot_caches(self, k: int) -> None:
        """Slot k's U/V blocks from its activations (its constant rows too)."""
        _, _, _, (ub, pre, up), (vb, post, vq) = self._views1[k]
        self._UT[8 * k : 8 * k + 8] = self._uc
        self._VT[8 * k : 8 * k + 8] = self._vc
        np.multiply(pre, up, out=ub)
        np.multiply(post, vq, out=vb)

    def _has_single_path(self) -> bool:
        return True

    def _step1(self, a0: np.ndarray) -> np.ndarray:
        if self.form == "window":
            return self._window_step(a0)
        if self.form == "compact caches":
            return self._compact_step(a0)
        k = self.head
        a, layers, out, (ub, pre, up), (vb, post, vq) = self._views1[k]
        a[: self.n_in] = a0
        pres: list[np.ndarray | None] = [None]
        quantized = self.activation_dtype != "float"
        for ut, x, vt, y in layers:
            z = (ut @ x) @ vt
            pres.append(z)
            np.tanh(z, out=y)
            if quantized:
                y[...] = self._act(z)
        if self.filled < self.mw:  # first use of this slot: its constant rows
            self._UT[8 * k : 8 * k + 8] = self._uc
            self._VT[8 * k : 8 * k + 8] = self._vc
        np.multiply(pre, up, out=ub)
        np.multiply(post, vq, out=vb)
        self._advance(k)
        self._pre = pres
        return out  # a view of slot k; Controller.step hands the caller a copy

    # --- compact caches (single controller, mid-sized window) -------------------------
    def _init_compact_caches(self) -> None:
        from wnchl.models.wnchl_products import LayerProducts, StepBook

        net, dt, m = self.net, self.dtype, self.mw
        n, n0 = net.n_neurons, net.sizes[0]
        self._n_pre = n_pre = n - net.sizes[-1]
        pre, post = slice(0, n_pre), slice(n0, n)
        e, a, b, c, d = (self.rules[0, :, i] for i in range(5))  # (N,) each
        half = dt.type(0.5)
        # Pre table E (n_pre, 3 + M): for each pre neuron the factors of every pre sum,
        # columns [1, D, A∘P̄, C∘p^0, ..., C∘p^(M-1)]. With x a layer's pre activations,
        # S = (η∘x) · E and T = x · E are all the pre sums [S_1, S_D, S_A, S_C^k ...] and
        # [T_1, ...]. Post table V (3 + M, n_post): rows ½[B∘Q̄, K·D, 1, C∘q^0, ...], so
        # z = S · V + η∘(T · V). Both products a layer read each table once
        # (wnchl_products.py). Column A∘P̄ and row B∘Q̄ follow P̄ every step, the K row
        # the fill; a slot's column and row are written with it.
        self._E = np.zeros((n_pre, 3 + m), dtype=dt)
        self._E[:, 0] = 1
        self._E[:, 1] = d[pre]
        self._e_a = np.ascontiguousarray(a[pre])  # times P̄ -> E[:, 2]
        self._e_c = np.ascontiguousarray(c[pre])  # times a slot's activations -> its column
        self._V = np.zeros((3 + m, n - n0), dtype=dt)
        self._V[2] = half
        self._v_b = half * b[post]  # times Q̄ -> V[0]
        self._v_d = half * d[post]  # times K -> V[1]
        self._v_c = half * c[post]  # times a slot's activations -> its V row
        self._eta = np.ascontiguousarray(e)
        self._act_row = act = np.zeros(n, dtype=dt)  # this step's activations
        off = net.neuron_offsets
        self._products = []
        for l in range(1, net.n_layers + 1):
            pr, po = slice(off[l - 1], off[l]), slice(off[l] - n0, off[l + 1] - n0)
            self._products.append(
                (
                    LayerProducts(
                        act[pr],
                        self._eta[pr],
                        self._E[pr],
                        self._V[:, po],
                        self._eta[off[l] : off[l + 1]],
                        np.zeros(po.stop - po.start, dtype=dt),
                    ),
                    act[off[l] : off[l + 1]],  # where this layer's output goes
                )
            )
        # P̄, the block sums and a slot's rows, in fixed orders as the products.
        self._book = StepBook(
            act=act,
            window=self.window[0],
            blocks=self._blocks[0],
            pbar=self._pbar[0],
            E=self._E,
            V=self._V,
            e_a=self._e_a,
            e_c=self._e_c,
            v_b=self._v_b,
            v_c=self._v_c,
            n0=n0,
            block=self._block,
        )
        self._cstep = (act[:n0], act[n0:], act[off[-2] :])  # φ(obs), post neurons, output

    def _fill_compact_slot(self, k: int) -> None:
        """Slot k's column of E and row of V from its activations."""
        a = self.window[0, k]
        np.multiply(self._e_c, a[: self._n_pre], out=self._E[:, 3 + k])
        np.multiply(self._v_c, a[self.n_in :], out=self._V[3 + k])

    def _compact_step(self, a0: np.ndarray) -> np.ndarray:
        a_in, post, out = self._cstep
        a_in[...] = a0
        k = self.head
        pres: list[np.ndarray | None] = [None]
        if self.filled == 0:  # no past step: W⁰ = 0
            post[...] = 0
            pres += [np.zeros(n, self.dtype) for n in self.net.sizes[1:]]
        else:
            sums = 3 + self.filled  # the pre sums in use
            self._book.before()
            quantized = self.activation_dtype != "float"
            for products, dst in self._products:
                z = products(sums)
                pres.append(z.copy())
                np.tanh(z, out=dst)
                if quantized:
                    dst[...] = self._act(z)
        # This step enters slot k (the oldest, once the window is full: no longer needed).
        self._book.after(k)
        self._last = k
        self.head = k + 1 if k + 1 < self.mw else 0
        if self.filled < self.mw:
            self.filled += 1
            self._set_k()
        self._pre = pres
        return out  # Controller.step hands the caller a copy
