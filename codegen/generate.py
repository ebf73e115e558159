"""Render a plastic controller as C99: ``NAME.h`` (sizes, state struct, API) and ``NAME.c``.

``NAME.c`` is data and configuration: the rule tables as ``static const`` arrays, a few
``#define`` lines that configure the hand-written step in
``c_runtime/wnchl_kernel_float.h`` (as emlearn's generated headers fill the tables of
``eml_net.h``), and ``NAME_step`` as one kernel call per layer with the layer's sizes.
Its length grows with the tables and by a line or two per layer, not with a copy of
the layer body per layer.

What the generated code guarantees (checked by the tests):

- sizes are compile-time constants; all tables are ``static const`` (flash on a
  microcontroller); all mutable state lives in one fixed-size ``NAME_state_t``;
- no malloc, no recursion, no VLA; the only stack array is WNcHL's ``4·M_w + 4``
  pre-neuron sums;
- index types are chosen by size: 16-bit (``uint_fast16_t``; ``int`` is 16-bit on AVR
  anyway) when every neuron and synapse index is below 2^16, else 32-bit;
- WNcHL (``variant="lowrank"``) computes with the low-rank identity of docs/models.md,
  so no ``n_in × n_out`` array exists anywhere; ``variant="naive"`` rebuilds every
  weight on the fly from the window (for the benchmark and as a cross-check only);
- rules are stored without ineffective entries: η once when every neuron shares it,
  A only for pre-synaptic neurons (layers 0..L-1), B only for post-synaptic neurons
  (layers 1..L). HL stores η folded into A..D (4W values): only the products matter.

Output is a pure function of the :class:`CModel`: no dates, so equal models give
byte-equal files (the bridge caches compiled libraries by content hash).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import jinja2
import numpy as np
from wnchl.c_runtime import read as read_runtime
from wnchl.c_runtime import runtime_headers

from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, DTYPES, MODELS

VARIANTS = ("lowrank", "naive")
_QBITS = {"int16": 15, "int8": 7}
MAX_MW = 0xFFFF  # the window's head and fill count are uint16_t


@dataclass(frozen=True)
class CModel:
    """Everything the templates need, as plain data.

    Attributes:
        name: C identifier used as prefix (``NAME_step``) and file name.
        model: ``"hl"``, ``"nchl"`` or ``"wnchl"``.
        sizes: layer sizes ``(n_0, ..., n_L)``.
        rules: ``(N, 5)`` (NcHL / WNcHL) or ``(W, 5)`` (HL) table ``[η, A, B, C, D]``.
        dtype: ``"float32"`` or ``"float64"`` (the C ``real_t``).
        mw: window length (WNcHL only).
        input_activation: ``"tanh"`` or ``"identity"``.
        w0: initial weights per layer, ``(n_{l-1}, n_l)`` each, or None for zeros
            (HL / NcHL only).
        variant: WNcHL step algorithm, ``"lowrank"`` (the export) or ``"naive"``.
        source: one line saying where the model came from (goes in the banner).
        activation_dtype: stored activations as ``"float"`` (``real_t``), ``"int16"``
            (Q15) or ``"int8"`` (Q7), rounded as ``wnchl.models.base.quantize`` does.
        arithmetic: ``"float"`` (``wnchl_kernel_float.h``) or ``"fixed"`` (integer
            arithmetic, ``wnchl_kernel_fixed.h``; ``dtype`` is then the float32 interface).
        fixed: for fixed arithmetic, the data of :func:`wnchl.fixedpoint.cdata.cdata`.
    """

    name: str
    model: str
    sizes: tuple[int, ...]
    rules: np.ndarray
    dtype: str = "float32"
    mw: int | None = None
    input_activation: str = "tanh"
    w0: list[np.ndarray] | None = None
    variant: str = "lowrank"
    source: str = ""
    version: str = field(default="")
    activation_dtype: str = "float"
    arithmetic: str = "float"
    fixed: dict | None = None  # fixed point: integer tables, exponents, widths (cdata)
    obs_bound: float = 1e4  # identity inputs clamp to ±this (wnchl.models.bounds.OBS_BOUND)


@dataclass(frozen=True)
class Layout:
    """Sizes derived from a CModel: what is stored where, in values."""

    n_neurons: int
    n_synapses: int
    rule_values: int  # values in static const tables (flash)
    state_values: int  # real_t values in the state struct
    state_counters: int  # uint16_t values in the state struct (ring head, filled count)
    window_values: int  # WNcHL: M_w·N (part of state_values)
    scratch_values: int  # this step's activations, N (part of state_values)
    weight_values: int  # HL / NcHL: W (part of state_values)
    stack_values: int  # real_t locals in the step function (WNcHL's sums)
    eta_uniform: bool

    def state_bytes(
        self, bytes_per_value: int, act_bytes: int | None = None, *, packed: bool = False
    ) -> int:
        """sizeof(NAME_state_t): LP64 and ILP32 pad to the largest member, AVR (``packed``)
        has no alignment at all.

        ``act_bytes``: bytes per stored activation (window + scratch) when they are
        fixed point (1 for Q7, 2 for Q15); default ``bytes_per_value``.
        """
        ab = bytes_per_value if act_bytes is None else act_bytes
        acts = self.window_values + self.scratch_values
        raw = (self.state_values - acts) * bytes_per_value + acts * ab + self.state_counters * 2
        if packed:
            return raw
        real_used = self.weight_values > 0 or ab == bytes_per_value
        align = max(bytes_per_value if real_used else ab, 2 if self.state_counters else 1)
        return -(-raw // align) * align

    @property
    def max_index(self) -> int:
        """The largest value an index of the step holds (a loop bound included)."""
        weights = self.n_synapses if self.weight_values else 0
        return max(self.n_neurons, weights, self.stack_values)

    @property
    def index_bits(self) -> int:
        """16 when every index fits ``uint16_t``, else 32."""
        return 16 if self.max_index <= 0xFFFF else 32


@dataclass(frozen=True)
class CSources:
    """Rendered files, name -> text (``NAME.h``, ``NAME.c``, runtime headers)."""

    name: str
    files: dict[str, str]
    layout: Layout

    @property
    def header(self) -> str:
        return self.files[f"{self.name}.h"]

    @property
    def source(self) -> str:
        return self.files[f"{self.name}.c"]


def _load_template(name: str) -> str:
    path = resources.files("wnchl.codegen").joinpath("templates", *name.split("/"))
    return path.read_text("utf-8")


_ENV = jinja2.Environment(
    loader=jinja2.FunctionLoader(_load_template),
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
    autoescape=False,
)


def _fmt(x: float, dtype: str) -> str:
    """Shortest literal that round-trips in the target precision (NAN / INFINITY: math.h)."""
    if not np.isfinite(x):  # only in recorded observations: rules are checked finite
        word = "NAN" if np.isnan(x) else ("INFINITY" if x > 0 else "-INFINITY")
        return word if dtype == "float32" else f"(double){word}"
    if dtype == "float32":
        return f"{np.float32(x)!s}f"
    return repr(float(x))


def _iarray(values: np.ndarray, per_line: int = 12) -> str:
    vals = [str(int(v)) + ("L" if abs(int(v)) > 32767 else "") for v in np.ravel(values)]
    lines = [", ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line)]
    return ",\n    ".join(lines)


def _carray(values: np.ndarray, dtype: str, per_line: int = 6) -> str:
    vals = [_fmt(v, dtype) for v in np.asarray(values, dtype=np.float64).ravel()]
    lines = [", ".join(vals[i : i + per_line]) for i in range(0, len(vals), per_line)]
    return ",\n    ".join(lines)


def layout(m: CModel) -> Layout:
    sizes = tuple(int(s) for s in m.sizes)
    n = sum(sizes)
    w = sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))
    eta_uniform = bool(np.all(m.rules[:, 0] == m.rules[0, 0]))
    if m.model == "hl":
        rule_values = 4 * w
    else:
        rule_values = (1 if eta_uniform else n) + (n - sizes[-1]) + (n - sizes[0]) + 2 * n
    if m.w0 is not None:
        rule_values += w  # W⁰ is a constant table too
    if m.model == "wnchl":
        mw = int(m.mw or 0)
        return Layout(n, w, rule_values, mw * n + n, 2, mw * n, n, 0, 2 * mw + 6, eta_uniform)
    return Layout(n, w, rule_values, w + n, 0, 0, n, w, 0, eta_uniform)


def _layer_rows(m: CModel) -> list[dict]:
    """One row per weight layer: sizes, first pre / post neuron, first synapse (the
    arguments of the kernel calls; WNcHL stores no weights and takes no w_off)."""
    sizes = tuple(int(s) for s in m.sizes)
    rows, pre, w_off = [], 0, 0
    for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
        rows.append(
            dict(
                n_in=n_in,
                n_out=n_out,
                pre=pre,
                post=pre + n_in,
                w_off=w_off,
            )
        )
        pre += n_in
        w_off += n_in * n_out
    return rows


def _context(m: CModel) -> dict:
    sizes = tuple(int(s) for s in m.sizes)
    lay = layout(m)
    layers = _layer_rows(m)
    rules = np.asarray(m.rules, dtype=np.float64)
    arrays: list[dict] = []

    def add(cname: str, values: np.ndarray, comment: str, macro: str | None) -> None:
        arrays.append(
            dict(
                cname=cname,
                macro=macro,  # the kernel's name for it (WNCHL_<macro>), None: via WNCHL_ETA
                length=int(np.size(values)),
                body=_carray(values, m.dtype),
                comment=comment,
            )
        )

    if m.model == "hl":
        eta = rules[:, 0]
        for k, col in enumerate("ABCD", start=1):
            add(
                f"{m.name}_e{col}",
                eta * rules[:, k],
                f"η·{col} per synapse (layer, pre i, post j order)",
                f"E{col}",
            )
    else:
        if not lay.eta_uniform:
            add(f"{m.name}_eta", rules[:, 0], "η per neuron", None)
        add(
            f"{m.name}_A",
            rules[: lay.n_neurons - sizes[-1], 1],
            "A per pre-synaptic neuron (layers 0..L-1)",
            "A",
        )
        add(
            f"{m.name}_B",
            rules[sizes[0] :, 2],
            "B per post-synaptic neuron (layers 1..L), index g - N_IN",
            "B",
        )
        add(f"{m.name}_C", rules[:, 3], "C per neuron", "C")
        add(f"{m.name}_D", rules[:, 4], "D per neuron", "D")
    if m.w0 is not None:
        add(
            f"{m.name}_w0",
            np.concatenate([np.ravel(w) for w in m.w0]),
            "initial weights W⁰ (layer, pre i, post j order)",
            "W0",
        )
    is32 = m.dtype == "float32"
    qbits = _QBITS.get(m.activation_dtype, 0)
    fxd = None
    if m.arithmetic == "fixed" and m.fixed is not None:
        fxd = dict(m.fixed)
        fxd["tables"] = [
            dict(t, length=len(t["values"]), body=_iarray(t["values"])) for t in m.fixed["tables"]
        ]
        fxd["tanh_len"] = len(m.fixed["tanh"])
        fxd["tanh_body"] = _iarray(m.fixed["tanh"])
    return dict(
        arithmetic=m.arithmetic,
        fxd=fxd,
        obs_bound=repr(float(m.obs_bound)),
        quant=bool(qbits),
        qbits=qbits,
        act_dtype=m.activation_dtype,
        act_ctype=f"int{qbits + 1}_t" if qbits else ("float" if is32 else "double"),
        name=m.name,
        N=m.name.upper(),
        model=m.model,
        model_label={"hl": "HL", "nchl": "NcHL", "wnchl": "WNcHL"}.get(m.model, m.model),
        variant=m.variant,
        dtype=m.dtype,
        real="float" if is32 else "double",
        sfx="f" if is32 else "",
        fx="f32" if is32 else "f64",
        sizes=sizes,
        sizes_str="-".join(str(s) for s in sizes),
        n_in=sizes[0],
        n_out=sizes[-1],
        n_layers=len(sizes) - 1,
        n_neurons=lay.n_neurons,
        n_synapses=lay.n_synapses,
        index_bits=lay.index_bits,
        index_type=f"uint_fast{lay.index_bits}_t",
        index_store=f"uint{lay.index_bits}_t",
        mw=int(m.mw or 0),
        phi=m.input_activation,
        layers=layers,
        arrays=arrays,
        eta_uniform=lay.eta_uniform,
        eta_const=_fmt(rules[0, 0], m.dtype),
        has_w0=m.w0 is not None,
        layout=lay,
        source=m.source,
        version=m.version,
    )


def check(m: CModel) -> None:
    """Programming-level checks (user-facing validation is in :mod:`wnchl.export`)."""
    if m.model not in MODELS:
        raise ValueError(f"unknown model {m.model!r}")
    if m.dtype not in DTYPES:
        raise ValueError(f"unknown dtype {m.dtype!r}")
    if m.variant not in VARIANTS or (m.variant == "naive" and m.model != "wnchl"):
        raise ValueError(f"variant {m.variant!r} not available for {m.model}")
    if m.model == "wnchl" and (m.mw is None or not 1 <= m.mw <= MAX_MW):
        raise ValueError(f"wnchl needs 1 <= mw <= {MAX_MW}")
    if m.model == "wnchl" and m.w0 is not None:
        raise ValueError("wnchl has no initial weights")
    if m.activation_dtype not in ACTIVATION_DTYPES:
        raise ValueError(f"unknown activation dtype {m.activation_dtype!r}")
    if m.activation_dtype != "float" and m.variant == "naive":
        raise ValueError("the naive variant keeps float activations only")
    if m.input_activation not in ("tanh", "identity"):
        raise ValueError(f"unknown input activation {m.input_activation!r}")
    if m.arithmetic not in ARITHMETICS:
        raise ValueError(f"unknown arithmetic {m.arithmetic!r}")
    if m.arithmetic == "fixed" and (
        m.fixed is None
        or m.variant != "lowrank"
        or m.dtype != "float32"
        or m.activation_dtype not in ("int8", "int16")
    ):
        raise ValueError("fixed arithmetic: float32 interface, int8 / int16 activations, data")


def generate(m: CModel) -> CSources:
    """Render ``NAME.h``, ``NAME.c`` and the runtime headers they include."""
    check(m)
    ctx = _context(m)
    body = "controller_fixed.c.j2" if m.arithmetic == "fixed" else "controller.c.j2"
    files = {
        f"{m.name}.h": _ENV.get_template("controller.h.j2").render(ctx),
        f"{m.name}.c": _ENV.get_template(body).render(ctx),
    }
    files.update({h: read_runtime(h) for h in runtime_headers(m.arithmetic)})
    return CSources(name=m.name, files=files, layout=ctx["layout"])


def render_bridge(m: CModel) -> str:
    """Host-only extras for the cffi bridge: sizeof(state) and a pointer to activations."""
    return _ENV.get_template("bridge.c.j2").render(_context(m))


def render_driver(m: CModel) -> str:
    """A stand-alone test program: reads T observations on stdin, writes actions on stdout."""
    return _ENV.get_template("driver.c.j2").render(_context(m))


def render_size_main(m: CModel) -> str:
    """A minimal firmware main for size measurement (see size_main.c.j2)."""
    return _ENV.get_template("size_main.c.j2").render(_context(m))


def render_cmake(m: CModel) -> dict[str, str]:
    """The export's CMake project: ``CMakeLists.txt`` (a static library target named
    after the export, also usable by ``add_subdirectory``) and the Zephyr module files
    ``zephyr/module.yml`` and ``zephyr/Kconfig``: relative path -> text."""
    ctx = _context(m)
    ctx.update(version=m.version or "0.0.0", cmake_version=_cmake_version(m.version))
    return {
        "CMakeLists.txt": _ENV.get_template("cmake/CMakeLists.txt.j2").render(ctx),
        "zephyr/module.yml": _ENV.get_template("cmake/module.yml.j2").render(ctx),
        "zephyr/Kconfig": _ENV.get_template("cmake/Kconfig.j2").render(ctx),
    }


def _cmake_version(version: str) -> str:
    """CMake's project VERSION takes numbers only: 0.1.0.dev3 -> 0.1.0."""
    nums = []
    for part in (version or "0").split("."):
        digits = "".join(ch for ch in part if ch.isdigit()) if part[:1].isdigit() else ""
        if not digits:
            break
        nums.append(str(int(digits)))
    return ".".join(nums[:4]) or "0"


def render_arduino(
    m: CModel,
    *,
    period_ms: int = 16,
    inputs: Sequence[Mapping[str, Any]] = (),
    outputs: Sequence[Mapping[str, Any]] = (),
    task: str = "",
    inputs_table: str = "",
    outputs_table: str = "",
    board_line: str = "",
) -> dict[str, str]:
    """The Arduino / PlatformIO library of an export: relative path -> text.

    ``library.properties`` (Arduino), ``library.json`` (PlatformIO), ``keywords.txt``,
    ``README.md``, ``src/`` (the generated C and its runtime headers) and
    ``examples/NAME/NAME.ino``, a sketch that reads each input as the task scales it
    and maps each action onto its actuator. ``inputs`` / ``outputs``: one mapping per
    value with ``name, what, unit, scale`` (text), ``c_scale`` (a C float expression
    in ``x``), ``clip``, ``low_c``, ``high_c``, ``range`` and, for inputs, ``neutral_c``.
    """
    ctx = _context(m)
    lay = ctx["layout"]
    adt = {"int8": 1, "int16": 2}.get(m.activation_dtype)
    ctx.update(
        version=m.version or "0.0.0",
        source=m.source or "policy",
        period_ms=period_ms,
        inputs=list(inputs),
        outputs=list(outputs),
        task=task,
        inputs_table=inputs_table,
        outputs_table=outputs_table,
        board_line=board_line or "see `wnchl export --target` for a whole firmware",
        state_bytes=lay.state_bytes(4 if m.dtype == "float32" else 8, adt),
        rule_bytes=lay.rule_values * (4 if m.dtype == "float32" else 8),
        description=(
            f"Plastic neural controller ({ctx['model_label']} {ctx['sizes_str']}) exported by "
            f"wnchl{f' for {task}' if task else ''}: fixed-size state, no malloc."
        ),
    )
    if len(ctx["inputs"]) != ctx["n_in"] or len(ctx["outputs"]) != ctx["n_out"]:
        raise ValueError(
            f"{len(ctx['inputs'])} inputs / {len(ctx['outputs'])} outputs described, "
            f"the net has {ctx['n_in']} / {ctx['n_out']}"
        )
    out = {f"src/{k}": v for k, v in generate(m).files.items()}
    for rel in ("library.properties", "library.json", "keywords.txt", "README.md"):
        out[rel] = _ENV.get_template(f"arduino/{rel}.j2").render(ctx)
    out[f"examples/{m.name}/{m.name}.ino"] = _ENV.get_template("arduino/example.ino.j2").render(ctx)
    return out


def render_live(m: CModel) -> str:
    """The live firmware: one control step per message from the simulator loop."""
    return _ENV.get_template("live.c.j2").render(_context(m))


def render_firmware(m: CModel, observations: np.ndarray, rec_source: str = "") -> str:
    """The replay firmware: ``observations`` (T, n_0) as a constant table, one step each."""
    obs = np.asarray(observations, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != int(m.sizes[0]) or obs.shape[0] < 1:
        raise ValueError(f"observations must be (T >= 1, {m.sizes[0]}), got {obs.shape}")
    ctx = _context(m)
    ctx.update(
        t_len=int(obs.shape[0]), rec_body=_carray(obs, m.dtype, per_line=4), rec_source=rec_source
    )
    return _ENV.get_template("firmware.c.j2").render(ctx)
