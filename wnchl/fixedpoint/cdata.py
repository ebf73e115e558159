"""The data of a fixed-point export: integer tables, exponents, C types (for codegen).

:func:`cdata` quantises a policy's rules exactly as :mod:`wnchl.fixedpoint.models` does
(the same functions) and returns plain data the templates render: table values, their
C types, the exponents as ``#define`` values and the integer widths the kernel needs,
chosen from the bounds of docs/export.md so that no integer can overflow.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wnchl.fixedpoint.formats import get_format, quantise_weights
from wnchl.fixedpoint.models import neuron_rules, synapse_rules
from wnchl.nets import Net


def cdata(
    model: str,
    sizes: tuple[int, ...],
    rules: np.ndarray,
    *,
    activation_dtype: str,
    mw: int | None,
    w0: list[np.ndarray] | None,
) -> dict[str, Any]:
    """Everything the fixed-point templates need beyond the float export's context."""
    fmt = get_format(activation_dtype)
    net = Net(tuple(sizes))
    act = "int8_t" if fmt.bits == 7 else "int16_t"
    n0, nl, n = sizes[0], sizes[-1], net.n_neurons
    tables: list[dict[str, Any]] = []
    defines: dict[str, int] = {}

    def add(cname: str, values: np.ndarray, ctype: str, macro: str | None, comment: str) -> None:
        tables.append(
            dict(
                cname=cname,
                values=np.asarray(values, np.int64).ravel(),
                ctype=ctype,
                macro=macro,
                comment=comment,
            )
        )

    eta_uniform = False
    eta_const = 0
    if model == "hl":
        q = synapse_rules(np.asarray(rules, np.float64)[None], fmt)
        for k in ("eA", "eB", "eC", "eD"):
            col = "η·" + k[1]
            add(
                k,
                q[k][0],
                act,
                "E" + k[1],
                f"{col} per synapse, Q(f) with f = {int(q['f_' + k][0])} (layer, pre i, post j)",
            )
            defines["F_E" + k[1]] = int(q["f_" + k][0])
    else:
        q = neuron_rules(np.asarray(rules, np.float64)[None], net, fmt)
        for k in ("eta", "A", "B", "C", "D"):
            defines["F_" + k.upper()] = int(q["f_" + k][0])
        eta = q["eta"][0]
        eta_uniform = bool(np.all(eta == eta[0]))
        eta_const = int(eta[0])
        if model == "wnchl" and fmt.bits == 7:
            # Q7 WNcHL: one 4-byte record per neuron and role, in the order the passes read
            # them (one flash stream per loop; a single 4-byte read on AVR)
            e, a_, b_, c_, d_ = (q[k][0] for k in ("eta", "A", "B", "C", "D"))
            f = defines
            add(
                "pre",
                np.stack([e, a_, c_, d_], axis=1)[: n - nl],
                act,
                "PRE_REC",
                f"pre-synaptic records {{η, A, C, D}} (Q{f['F_ETA']}, Q{f['F_A']}, "
                f"Q{f['F_C']}, Q{f['F_D']}), neurons 0 .. N - n_L - 1",
            )
            add(
                "post",
                np.stack([e, b_, c_, d_], axis=1)[n0:],
                act,
                "POST_REC",
                f"post-synaptic records {{η, B, C, D}} (Q{f['F_ETA']}, Q{f['F_B']}, "
                f"Q{f['F_C']}, Q{f['F_D']}), neurons n_0 .. N - 1 (index g - N_IN)",
            )
        else:
            if not eta_uniform:
                add("eta", eta, act, None, f"η per neuron, Q{defines['F_ETA']}")
            add("A", q["A"][0][: n - nl], act, "A", f"A per pre-synaptic neuron, Q{defines['F_A']}")
            add(
                "B",
                q["B"][0][n0:],
                act,
                "B",
                f"B per post-synaptic neuron (index g - N_IN), Q{defines['F_B']}",
            )
            add("C", q["C"][0], act, "C", f"C per neuron, Q{defines['F_C']}")
            add("D", q["D"][0], act, "D", f"D per neuron, Q{defines['F_D']}")
    if w0 is not None:
        add(
            "w0",
            np.concatenate([quantise_weights(w).ravel() for w in w0]),
            "int32_t",
            "W0",
            "initial weights W⁰ in Q16 (layer, pre i, post j)",
        )
    # Integer widths from the bounds (docs/export.md): Q7 fits int32 (int24 on AVR when it
    # can), Q15's 30-bit products need int64 sums.
    m = int(mw or 1)
    n_in_max = max(sizes[:-1])
    amax2 = fmt.amax * fmt.amax
    # the largest WNCHL_SUM value: a pre-synaptic sum, or a post-side sum over the slots
    sum_bound = max(n_in_max * m * amax2, m * fmt.amax * 255 + (1 << 15))
    if fmt.bits == 7 and sum_bound < 2**31:
        sum_type, sum64 = "int32_t", False
    else:
        sum_type, sum64 = "int64_t", True
    dwide64 = fmt.bits != 7
    return dict(
        bits=fmt.bits,
        act_ctype=act,
        wide=("int16_t" if fmt.wide_bits == 16 else "int32_t"),
        dwide="int64_t" if dwide64 else "int32_t",
        dwide64=dwide64,
        sum=sum_type,
        sum64=sum64,
        sum24=(not sum64) and sum_bound < 2**23,
        wb=fmt.wide_bits - 2,
        zfrac=fmt.zfrac,
        zmax=fmt.zmax,
        interp=fmt.interp_bits,
        phi_cap=fmt.phi_cap,
        lg=(m - 1).bit_length(),
        tanh=fmt.tanh_table,
        defines=defines,
        tables=tables,
        eta_uniform=eta_uniform,
        eta_const=eta_const,
        rule_bytes=sum(
            len(t["values"]) * (4 if t["ctype"] == "int32_t" else (1 if act == "int8_t" else 2))
            for t in tables
        ),
    )
