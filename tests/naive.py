"""Deliberately naive reference models: explicit loops over neurons and synapses.

Independent of wnchl.models (no low-rank identity, no vectorisation), so a test
comparing the two can fail when either is wrong.
"""

from __future__ import annotations

import math

import numpy as np


def _phi(x: float, input_activation: str) -> float:
    return math.tanh(x) if input_activation == "tanh" else x


def _ident(x: float) -> float:
    return x


def _forward(sizes, weights, obs, input_activation, q=_ident):
    acts = [[q(_phi(float(v), input_activation)) for v in obs]]
    for l in range(1, len(sizes)):
        w = weights[l - 1]
        layer = []
        for j in range(sizes[l]):
            s = 0.0
            for i in range(sizes[l - 1]):
                s += acts[-1][i] * w[i][j]
            layer.append(q(math.tanh(s)))
        acts.append(layer)
    return acts


def _nchl_delta(sizes, rules, acts, l, i, j):
    off = [0]
    for n in sizes:
        off.append(off[-1] + n)
    pi, pj = off[l - 1] + i, off[l] + j
    ei, ai, ci, di = rules[pi][0], rules[pi][1], rules[pi][3], rules[pi][4]
    ej, bj, cj, dj = rules[pj][0], rules[pj][2], rules[pj][3], rules[pj][4]
    x, y = acts[l - 1][i], acts[l][j]
    return 0.5 * (ei + ej) * (ai * x + bj * y + ci * cj * x * y + di * dj)


class NaiveNcHL:
    def __init__(self, sizes, rules, w0=None, input_activation="tanh"):
        self.sizes, self.rules, self.phi = list(sizes), np.asarray(rules).tolist(), input_activation
        self.w0 = w0

    def reset(self):
        self.w = [
            [
                [
                    0.0 if self.w0 is None else float(self.w0[l][i][j])
                    for j in range(self.sizes[l + 1])
                ]
                for i in range(self.sizes[l])
            ]
            for l in range(len(self.sizes) - 1)
        ]

    def step(self, obs):
        acts = _forward(self.sizes, self.w, obs, self.phi)
        for l in range(1, len(self.sizes)):
            for i in range(self.sizes[l - 1]):
                for j in range(self.sizes[l]):
                    self.w[l - 1][i][j] += _nchl_delta(self.sizes, self.rules, acts, l, i, j)
        return np.array(acts[-1])


class NaiveWNcHL:
    """Rebuilds every weight from the window at every step, by explicit loops."""

    def __init__(self, sizes, rules, mw, input_activation="tanh", q=_ident):
        self.sizes, self.rules = list(sizes), np.asarray(rules).tolist()
        self.mw, self.phi, self.q = mw, input_activation, q

    def reset(self):
        self.history = []  # list of past activation lists, newest last

    def step(self, obs):
        window = self.history[-self.mw :] if self.history else []
        w = []
        for l in range(1, len(self.sizes)):
            layer = []
            for i in range(self.sizes[l - 1]):
                row = []
                for j in range(self.sizes[l]):
                    row.append(sum(_nchl_delta(self.sizes, self.rules, a, l, i, j) for a in window))
                layer.append(row)
            w.append(layer)
        acts = _forward(self.sizes, w, obs, self.phi, self.q)
        self.history.append(acts)
        return np.array(acts[-1])


class NaiveHL:
    def __init__(self, sizes, rules, input_activation="tanh"):
        self.sizes, self.rules, self.phi = list(sizes), np.asarray(rules).tolist(), input_activation

    def reset(self):
        self.w = [
            [[0.0] * self.sizes[l + 1] for _ in range(self.sizes[l])]
            for l in range(len(self.sizes) - 1)
        ]

    def step(self, obs):
        acts = _forward(self.sizes, self.w, obs, self.phi)
        k = 0
        for l in range(1, len(self.sizes)):
            for i in range(self.sizes[l - 1]):
                for j in range(self.sizes[l]):
                    e, a, b, c, d = self.rules[k]
                    x, y = acts[l - 1][i], acts[l][j]
                    self.w[l - 1][i][j] += e * (a * x + b * y + c * x * y + d)
                    k += 1
        return np.array(acts[-1])


class DenseWNcHL:
    """WNcHL by brute force with numpy: every step rebuilds each weight matrix as the sum
    of the dense ΔW of every window slot (no low-rank identity), then a plain forward.

    Vectorised only so that windows of ~1000 slots stay cheap to test; checked against
    the loop version above on small windows.
    """

    def __init__(self, sizes, rules, mw, input_activation="tanh"):
        self.sizes, self.rules = list(sizes), np.asarray(rules, dtype=np.float64)
        self.mw, self.phi = mw, input_activation
        self.off = np.concatenate([[0], np.cumsum(sizes)])

    def reset(self):
        self.past = np.zeros((self.mw, self.off[-1]))  # the last M_w steps, in ring order
        self.t = 0

    def _delta(self, acts, l):
        """ΔW of weight layer l for each slot: (K, n_{l-1}, n_l)."""
        pre = self.rules[self.off[l - 1] : self.off[l]]
        post = self.rules[self.off[l] : self.off[l + 1]]
        x = acts[:, self.off[l - 1] : self.off[l], None]  # (K, n_in, 1)
        y = acts[:, None, self.off[l] : self.off[l + 1]]  # (K, 1, n_out)
        eta = 0.5 * (pre[:, 0, None] + post[None, :, 0])
        return eta * (
            pre[:, 1, None] * x
            + post[None, :, 2] * y
            + pre[:, 3, None] * post[None, :, 3] * x * y
            + pre[:, 4, None] * post[None, :, 4]
        )

    def step(self, obs):
        window = self.past[: min(self.t, self.mw)] if self.t else None
        obs = np.asarray(obs, dtype=np.float64)
        a = [np.tanh(obs) if self.phi == "tanh" else obs]
        for l in range(1, len(self.sizes)):
            if window is None:
                w = np.zeros((self.sizes[l - 1], self.sizes[l]))
            else:
                w = self._delta(window, l).sum(axis=0)
            a.append(np.tanh(a[-1] @ w))
        self.past[self.t % self.mw] = np.concatenate(a)
        self.t += 1
        return a[-1]


# ---- fixed point: the definitions of docs/export.md, one integer at a time -----------


def _floor_shift(v: int, s: int) -> int:
    """floor(v / 2^s) (exact for any sign), v * 2^-s for s < 0."""
    return v // (1 << s) if s >= 0 else v * (1 << -s)


def _round_shift(v: int, s: int) -> int:
    return _floor_shift(v + (1 << (s - 1)), s) if s > 0 else _floor_shift(v, s)


def fixed_wnchl_run(sizes, q, mw, a0_stream, fmt):
    """Actions (ints) of a fixed-point WNcHL over a stream of layer-0 activations (ints).

    ``q``: the quantised rules of :func:`wnchl.fixedpoint.models.neuron_rules` for one
    controller (dict of int arrays and exponents); ``fmt``: a Format.
    """
    b, lg = fmt.bits, (mw - 1).bit_length()
    wb = fmt.wide_bits - 2
    off = [0]
    for n in sizes:
        off.append(off[-1] + n)
    n_all = off[-1]
    eta = [int(v) for v in q["eta"]]
    ra, rb, rc, rd = ([int(v) for v in q[k]] for k in ("A", "B", "C", "D"))
    fe, fa, fb, fc, fd = (int(q["f_" + k]) for k in ("eta", "A", "B", "C", "D"))
    parts = {"A": fa + fe, "1": fe + fb - lg, "C": 2 * fc + fe - lg, "D": 2 * fd + fe - lg}
    window = [[0] * n_all for _ in range(mw)]
    head = filled = 0
    table = [int(v) for v in fmt.tanh_table]

    def tanh_q(z):
        m = abs(z)
        if fmt.interp_bits == 0:
            y = table[min(m, len(table) - 1)]
        else:
            i = m >> fmt.interp_bits
            if i >= len(table) - 1:
                y = table[-1]
            else:
                frac = m & ((1 << fmt.interp_bits) - 1)
                y = table[i] + _round_shift((table[i + 1] - table[i]) * frac, fmt.interp_bits)
        return -y if z < 0 else y

    out = []
    for a0 in a0_stream:
        act = [0] * n_all
        act[: sizes[0]] = [int(v) for v in a0]
        for l in range(1, len(sizes)):
            sums = {(p, v): 0 for p in ("A", "1", "D") for v in "ts"}
            sums.update({("C", v, k): 0 for v in "ts" for k in range(mw)})
            for i in range(off[l - 1], off[l]):
                x = act[i]
                xt = _round_shift(eta[i] * x, b)
                for v, y in (("t", x), ("s", xt)):
                    sums["1", v] += y
                    sums["D", v] += rd[i] * y
                    for k in range(mw):
                        m = _round_shift(y * window[k][i], b)
                        sums["A", v] += ra[i] * m
                        sums["C", v, k] += rc[i] * m
            phi = fmt.phi_cap
            for key, val in sums.items():
                phi = min(phi, parts[key[0]] + wb - abs(val).bit_length())
            v = {key: _floor_shift(val, parts[key[0]] - phi) for key, val in sums.items()}
            for j in range(off[l], off[l + 1]):
                e = eta[j]

                def g(key_s, key_t, e=e, v=v):
                    return v[key_s] + _round_shift(e * v[key_t], b)

                ga, g1, gd = (
                    g(("A", "s"), ("A", "t")),
                    g(("1", "s"), ("1", "t")),
                    g(("D", "s"), ("D", "t")),
                )
                qs = [window[k][j] for k in range(mw)]
                qgc = sum(qs[k] * g(("C", "s", k), ("C", "t", k)) for k in range(mw))
                two_z = (
                    ga
                    + rb[j] * _round_shift(sum(qs) * g1, b + lg)
                    + rc[j] * _round_shift(qgc, b + lg)
                    + rd[j] * _round_shift(filled * gd, lg)
                )
                s = phi + 1 - fmt.zfrac
                if s >= 0:
                    z = _round_shift(two_z, s)
                else:
                    z = two_z * (1 << -s)
                z = max(-fmt.zmax, min(fmt.zmax, z))
                act[j] = tanh_q(z)
        window[head] = act
        head = (head + 1) % mw
        filled = min(filled + 1, mw)
        out.append(act[-sizes[-1] :])
    return out
