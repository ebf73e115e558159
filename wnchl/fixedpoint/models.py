"""Fixed-point HL, NcHL and WNcHL in numpy: the integer arithmetic the C runtime runs.

Every controller is population-batched (leading axis P, hidden for a single controller)
and computes in int64 numpy arrays exactly what ``c_runtime/wnchl_kernel_fixed.h``
computes in C (int8 / int16 / int32 / int64 integers), so the actions are bit-identical
on every target. docs/export.md ("Fixed-point arithmetic") states the formats, scales,
roundings and saturations; :mod:`wnchl.fixedpoint.formats` holds the primitives.

Observations come in as floats (converted in float32, as the C step does) and actions
go out as float32 values ``q / 2^B``.
"""

from __future__ import annotations

import numpy as np

from wnchl.errors import WnchlError
from wnchl.fixedpoint.formats import (
    WEIGHT_FRAC,
    WEIGHT_MAX,
    Format,
    bitlen,
    get_format,
    observations,
    quantise,
    quantise_weights,
    rnd,
    rule_exponent,
    shr,
    tanh_fixed,
    to_zfrac,
)
from wnchl.models.base import rule_table
from wnchl.models.nchl import initial_weights
from wnchl.models.options import ControllerOptions
from wnchl.nets import Net

# NcHL / HL: the update's terms are aligned to Q(WEIGHT_FRAC + GUARD) before one rounding.
GUARD = 8


def neuron_rules(rules: np.ndarray, net: Net, fmt: Format) -> dict[str, np.ndarray]:
    """Quantise an NcHL / WNcHL table (P, N, 5): per column integers and exponent f_c.

    Only effective entries set a column's exponent: A of pre-synaptic neurons, B of
    post-synaptic ones. Returns ``{"eta", "A", "B", "C", "D"}`` (P, N) int64 and
    ``{"f_eta", ...}`` (P,) int64 (ineffective entries are quantised but unused).
    """
    n = net.n_neurons
    effective = {
        "eta": slice(0, n),
        "A": slice(0, n - net.sizes[-1]),
        "B": slice(net.sizes[0], n),
        "C": slice(0, n),
        "D": slice(0, n),
    }
    out: dict[str, np.ndarray] = {}
    for c, (name, sl) in enumerate(effective.items()):
        col = rules[..., c]
        f = rule_exponent(col[:, sl], fmt)
        out[name] = quantise(col, f, fmt)
        out["f_" + name] = f
    return out


def synapse_rules(rules: np.ndarray, fmt: Format) -> dict[str, np.ndarray]:
    """Quantise an HL table (P, W, 5): the products ηA, ηB, ηC, ηD per synapse."""
    out: dict[str, np.ndarray] = {}
    eta = rules[..., 0]
    for c, name in enumerate(("eA", "eB", "eC", "eD"), start=1):
        col = eta * rules[..., c]
        f = rule_exponent(col, fmt)
        out[name] = quantise(col, f, fmt)
        out["f_" + name] = f
    return out


def _shr_int(v: int, e: int) -> int:
    """shr for one Python int."""
    return v >> min(e, 62) if e >= 0 else v << -e


class FixedBase:
    """Shared interface: reset(), step(obs) -> float32 actions, counts of bad values."""

    model = ""
    arithmetic = "fixed"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions,
        *,
        batched: bool = False,
    ) -> None:
        if not isinstance(options, ControllerOptions):
            raise WnchlError(f"options must be a ControllerOptions, got {type(options).__name__}")
        self.net = Net(tuple(sizes))
        self.options = options
        self.fmt = get_format(options.activation_dtype)
        self.activation_dtype = options.activation_dtype
        self.input_activation = options.input_activation
        self.dtype = np.dtype(np.float32)  # observations and actions at the interface
        r = rule_table(self.net, self.model, rules, batched)
        self.batched = batched
        self.population = r.shape[0]
        self.rules = r
        self.n_in = self.net.sizes[0]
        self.n_out = self.net.sizes[-1]
        self.act = np.zeros((self.population, self.net.n_neurons), dtype=np.int64)
        self._shape = (self.population, self.n_in) if batched else (self.n_in,)
        self._stepped = False

    def reset(self) -> None:
        zero: int | np.ndarray = np.zeros(self.population, np.int64) if self.batched else 0
        self.last_nonfinite = zero
        self.nonfinite_total = zero
        self.act[...] = 0
        self._stepped = False
        self._reset()

    def step(self, obs: np.ndarray) -> np.ndarray:
        try:  # what the float controllers accept and refuse, in the same words
            x = np.asarray(obs)
        except (TypeError, ValueError) as e:  # ragged lists
            raise WnchlError(f"observation must be {self._shape} real numbers: {e}") from None
        if x.dtype.kind not in "biuf":  # strings, objects, complex numbers
            raise WnchlError(f"observation must be {self._shape} real numbers, got {x.dtype}")
        if x.shape != self._shape:
            raise WnchlError(f"observation must have shape {self._shape}, got {x.shape}")
        a0, bad = observations(
            x.reshape(self.population, self.n_in), self.fmt, self.input_activation
        )
        if self.batched:
            self.last_nonfinite = bad
        else:
            self.last_nonfinite = int(bad[0])
        self.nonfinite_total = self.nonfinite_total + self.last_nonfinite
        self.act[:, : self.n_in] = a0
        self._forward()
        self._plastic()
        self._stepped = True
        out = self.act[:, -self.n_out :].astype(np.float32) * np.float32(1.0 / self.fmt.scale)
        return out if self.batched else out[0]

    @property
    def activations(self) -> list[np.ndarray]:
        """Activations of every layer at the last step as float32 ``q / 2^B``."""
        if not self._stepped:
            return []
        off = self.net.neuron_offsets
        a = self.act.astype(np.float32) * np.float32(1.0 / self.fmt.scale)
        if not self.batched:
            a = a[0]
        return [a[..., off[l] : off[l + 1]] for l in range(self.net.n_layers + 1)]

    def _act(self, z_t: np.ndarray) -> np.ndarray:
        return tanh_fixed(z_t, self.fmt)

    def _reset(self) -> None:
        raise NotImplementedError

    def _forward(self) -> None:
        raise NotImplementedError

    def _plastic(self) -> None:
        raise NotImplementedError


class FixedWNcHL(FixedBase):
    """WNcHL with integer arithmetic: the low-rank identity over the window (docs/export.md).

    Per layer, the pre-synaptic pass forms exact integer sums of the two input vectors
    x (the activations) and x̃ = rnd(η·x) (η-weighted); a per-step block exponent Φ
    reduces them to post operands that fit 15 (Q7) / 31 (Q15) bits; the post-synaptic
    pass combines them with each neuron's rules and window values.
    """

    model = "wnchl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions,
        *,
        mw: int,
        batched: bool = False,
    ) -> None:
        super().__init__(sizes, rules, options, batched=batched)
        if isinstance(mw, bool) or int(mw) != mw or mw < 1:
            raise WnchlError(f"WNcHL needs a window M_w >= 1, got {mw!r}")
        self.mw = int(mw)
        self.q = neuron_rules(self.rules, self.net, self.fmt)
        self.window = np.zeros((self.population, self.mw, self.net.n_neurons), dtype=np.int64)
        self.lg = (self.mw - 1).bit_length()  # L = ceil(log2 M_w)
        q, lg = self.q, self.lg
        # f'' of each part A, 1, C, D (docs/export.md): what a post operand's shift absorbs.
        fpp = np.stack(
            [
                q["f_A"] + q["f_eta"],
                q["f_eta"] + q["f_B"] - lg,
                2 * q["f_C"] + q["f_eta"] - lg,
                2 * q["f_D"] + q["f_eta"] - lg,
            ],
            axis=1,
        )  # (P, 4)
        self._fpp = fpp
        off = self.net.neuron_offsets
        self._layers = []
        for l in range(1, self.net.n_layers + 1):
            pre, post = slice(off[l - 1], off[l]), slice(off[l], off[l + 1])
            self._layers.append(
                (
                    pre,
                    post,
                    q["eta"][:, None, pre].copy(),  # (P, 1, n_in)
                    q["A"][:, None, None, pre].copy(),  # (P, 1, 1, n_in)
                    q["C"][:, None, None, pre].copy(),
                    q["D"][:, None, pre].copy(),
                    q["eta"][:, None, post].copy(),  # (P, 1, n_out)
                    q["B"][:, post].copy(),
                    q["C"][:, post].copy(),
                    q["D"][:, post].copy(),
                )
            )
        self._layers1 = [  # member 0's views for the single-controller path
            (pre, post, e[0, 0], a[0, 0, 0], c[0, 0, 0], d[0, 0], ej[0, 0], bj[0], cj[0], dj[0])
            for pre, post, e, a, c, d, ej, bj, cj, dj in self._layers
        ]
        self.reset()

    def _reset(self) -> None:
        self.window[...] = 0
        self.head = 0
        self.filled = 0
        self.phi: list[np.ndarray] = []

    def _forward(self) -> None:
        if not self.batched:
            self._forward1()
            return
        fmt, b, lg = self.fmt, self.fmt.bits, self.lg
        wb = fmt.wide_bits - 2
        kfill = self.filled
        self.phi = []
        for pre, post, eta_i, a_i, c_i, d_i, eta_j, b_j, c_j, d_j in self._layers:
            x = self.act[:, None, pre]  # (P, 1, n_in)
            xs = np.concatenate([x, rnd(eta_i * x, b)], axis=1)  # (P, 2, n_in): [x, x̃]
            p = self.window[:, None, :, pre]  # (P, 1, M, n_in); empty slots are zeros
            m = rnd(xs[:, :, None, :] * p, b)  # (P, 2, M, n_in): m_k and m̃_k
            # the exact sums, [t, s] per part: A (P, 2), 1 (P, 2), C (P, 2, M), D (P, 2)
            s_a = (a_i * m).sum(axis=(2, 3))
            s_1 = xs.sum(axis=2)
            s_c = (c_i * m).sum(axis=3)
            s_d = (d_i * xs).sum(axis=2)
            # Φ: the largest format in which every post operand fits wb bits
            bits = np.stack(
                [
                    bitlen(np.bitwise_or.reduce(np.abs(v).reshape(len(v), -1), axis=1))
                    for v in (s_a, s_1, s_c, s_d)
                ],
                axis=1,
            )  # (P, 4)
            phi = np.minimum(np.min(self._fpp + wb - bits, axis=1), fmt.phi_cap)  # (P,)
            e = (self._fpp - phi[:, None])[:, :, None]  # (P, 4, 1) shifts per part
            v_a, v_1, v_d = shr(s_a, e[:, 0]), shr(s_1, e[:, 1]), shr(s_d, e[:, 3])
            v_c = shr(s_c, e[:, 2, :, None])  # (P, 2, M)
            # post-synaptic pass: g = v_s + rnd(η·v_t, B)
            g_a = v_a[:, 1, None] + rnd(eta_j[:, 0] * v_a[:, 0, None], b)  # (P, n_out)
            g_1 = v_1[:, 1, None] + rnd(eta_j[:, 0] * v_1[:, 0, None], b)
            g_d = v_d[:, 1, None] + rnd(eta_j[:, 0] * v_d[:, 0, None], b)
            g_c = v_c[:, 1, :, None] + rnd(eta_j * v_c[:, 0, :, None], b)  # (P, M, n_out)
            qw = self.window[:, :, post]  # (P, M, n_out)
            two_z = (
                g_a
                + b_j * rnd(qw.sum(axis=1) * g_1, b + lg)
                + c_j * rnd((qw * g_c).sum(axis=1), b + lg)
                + d_j * rnd(kfill * g_d, lg)
            )
            z = to_zfrac(two_z, (phi + 1 - fmt.zfrac)[:, None], fmt)
            self.act[:, post] = self._act(z)
            self.phi.append(phi)

    def _forward1(self) -> None:
        """The same arithmetic for one controller: 1-D arrays, the few layer sums and their
        shifts as Python ints (fewer numpy calls; tests check it against the batch)."""
        fmt, b, lg = self.fmt, self.fmt.bits, self.lg
        wb, cap = fmt.wide_bits - 2, fmt.phi_cap
        kfill = self.filled
        fa, f1, fc, fd = (int(f) for f in self._fpp[0])
        act, win = self.act[0], self.window[0]
        hb, bl = 1 << (b - 1), b + lg
        hbl = 1 << (bl - 1)
        self.phi = []
        for pre, post, eta_i, a_i, c_i, d_i, eta_j, b_j, c_j, d_j in self._layers1:
            x = act[pre]
            xs = np.stack([x, (eta_i * x + hb) >> b])  # (2, n_in): [x, x̃]
            m = (xs[:, None, :] * win[:, pre] + hb) >> b  # (2, M, n_in)
            s_a = (m @ a_i).sum(axis=1).tolist()  # [t, s]
            s_1 = xs.sum(axis=1).tolist()
            s_d = (xs @ d_i).tolist()
            s_c = (m @ c_i).tolist()  # [[t per slot], [s per slot]]
            need = [
                max(abs(v) for v in s_a).bit_length(),
                max(abs(v) for v in s_1).bit_length(),
                max(abs(v) for r in s_c for v in r).bit_length(),
                max(abs(v) for v in s_d).bit_length(),
            ]
            phi = min(
                cap, fa + wb - need[0], f1 + wb - need[1], fc + wb - need[2], fd + wb - need[3]
            )
            # operand rows [A, 1, D, C_1 .. C_M], t and s: the sums floor-shifted by f'' - Φ
            shifts = [fa - phi, f1 - phi, fd - phi] + [fc - phi] * self.mw
            t = [s_a[0], s_1[0], s_d[0], *s_c[0]]
            u = [s_a[1], s_1[1], s_d[1], *s_c[1]]
            v_t = np.array([_shr_int(v, e) for v, e in zip(t, shifts, strict=True)])
            v_s = np.array([_shr_int(v, e) for v, e in zip(u, shifts, strict=True)])
            g = v_s[:, None] + ((eta_j * v_t[:, None] + hb) >> b)  # (3 + M, n_out)
            qw = win[:, post]
            two_z = (
                g[0]
                + b_j * ((qw.sum(axis=0) * g[1] + hbl) >> bl)
                + c_j * (((qw * g[3:]).sum(axis=0) + hbl) >> bl)
                + d_j * rnd(kfill * g[2], lg)
            )
            act[post] = self._act(to_zfrac(two_z, phi + 1 - fmt.zfrac, fmt))
            self.phi.append(np.array([phi]))

    def _plastic(self) -> None:
        self.window[:, self.head] = self.act
        self.head = (self.head + 1) % self.mw
        self.filled = min(self.filled + 1, self.mw)


class FixedWeighted(FixedBase):
    """HL / NcHL: int32 weights in Q16 (saturating), forward sums exact in int64."""

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions,
        *,
        batched: bool = False,
    ) -> None:
        super().__init__(sizes, rules, options, batched=batched)
        w0 = initial_weights(self.net.sizes, options.w0, options.seed)
        self._w0 = [quantise_weights(w) for w in w0]
        self.w = [np.zeros((self.population, *w.shape), dtype=np.int64) for w in w0]

    def _reset(self) -> None:
        for w, w0 in zip(self.w, self._w0, strict=True):
            w[...] = w0

    @property
    def weights(self) -> list[np.ndarray]:
        """Weights per layer as int64 integers in Q16."""
        return self.w if self.batched else [w[0] for w in self.w]

    def _forward(self) -> None:
        off = self.net.neuron_offsets
        s = self.fmt.bits + WEIGHT_FRAC - self.fmt.zfrac
        for l, w in enumerate(self.w):
            x = self.act[:, off[l] : off[l + 1]]
            z = np.einsum("pi,pij->pj", x, w)
            self.act[:, off[l + 1] : off[l + 2]] = self._act(to_zfrac(z, s, self.fmt))

    def _update(self, l: int, dw: np.ndarray) -> None:
        np.clip(self.w[l] + dw, -WEIGHT_MAX, WEIGHT_MAX, out=self.w[l])


class FixedNcHL(FixedWeighted):
    """NcHL: Δw = ½(η_i + η_j)(A_i p + B_j q + C_i C_j p q + D_i D_j), in integers."""

    model = "nchl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions,
        *,
        batched: bool = False,
    ) -> None:
        super().__init__(sizes, rules, options, batched=batched)
        self.q = neuron_rules(self.rules, self.net, self.fmt)
        self.reset()

    def _plastic(self) -> None:
        q, b, off = self.q, self.fmt.bits, self.net.neuron_offsets
        g = WEIGHT_FRAC + GUARD
        col = lambda a: a[:, None]  # noqa: E731
        for l in range(self.net.n_layers):
            pre, post = slice(off[l], off[l + 1]), slice(off[l + 1], off[l + 2])
            p, y = self.act[:, pre], self.act[:, post]
            ap = rnd(q["A"][:, pre] * p, col(q["f_A"]) + b - g)  # Q(g)
            bq = rnd(q["B"][:, post] * y, col(q["f_B"]) + b - g)
            cp = rnd(q["C"][:, pre] * p, b)  # Q(f_C)
            cq = rnd(q["C"][:, post] * y, b)
            fc, fd = q["f_C"][:, None, None], q["f_D"][:, None, None]
            inner = (
                ap[:, :, None]
                + bq[:, None, :]
                + rnd(cp[:, :, None] * cq[:, None, :], 2 * fc - g)
                + rnd(q["D"][:, pre, None] * q["D"][:, None, post], 2 * fd - g)
            )
            e = q["eta"][:, pre, None] + q["eta"][:, None, post]
            dw = rnd(e * inner, q["f_eta"][:, None, None] + g + 1 - WEIGHT_FRAC)
            self._update(l, dw)


class FixedHL(FixedWeighted):
    """HL: Δw = ηA p + ηB q + ηC p q + ηD per synapse, in integers."""

    model = "hl"

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions,
        *,
        batched: bool = False,
    ) -> None:
        super().__init__(sizes, rules, options, batched=batched)
        self.q = synapse_rules(self.rules, self.fmt)
        self.reset()

    def _plastic(self) -> None:
        q, b = self.q, self.fmt.bits
        g = WEIGHT_FRAC + GUARD
        off, soff = self.net.neuron_offsets, self.net.synapse_offsets
        for l, w in enumerate(self.w):
            n_in, n_out = w.shape[1:]
            sl = slice(soff[l], soff[l + 1])
            r = {k: q[k][:, sl].reshape(-1, n_in, n_out) for k in ("eA", "eB", "eC", "eD")}
            f = {k: q["f_" + k][:, None, None] for k in ("eA", "eB", "eC", "eD")}
            p = self.act[:, off[l] : off[l + 1], None]
            y = self.act[:, None, off[l + 1] : off[l + 2]]
            acc = (
                rnd(r["eA"] * p, f["eA"] + b - g)
                + rnd(r["eB"] * y, f["eB"] + b - g)
                + rnd(r["eC"] * rnd(p * y, b), f["eC"] + b - g)
                + rnd(r["eD"], f["eD"] - g)
            )
            self._update(l, rnd(acc, GUARD))
