"""Policy -> C: validation, the codegen model, the files on disk and the memory report.

``export_policy(policy, out_dir, name=..., dtype=...)`` writes ``NAME.h``, ``NAME.c``,
the runtime headers, ``CMakeLists.txt`` + ``zephyr/`` (a CMake library target, a Zephyr
module) and ``NAME.memory.json`` / ``NAME.memory.txt`` and returns an
:class:`ExportResult`; :func:`export_arduino` writes the same export as an Arduino /
PlatformIO library; :func:`c_controller` compiles an export and returns it as a
controller.
Policies with non-finite rules, unknown models and names that are not usable C
identifiers are refused with a one-line :class:`ExportError`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import wnchl
from wnchl.cbridge import OPT, STRICT, BuildError, CController, build, load_library, object_sizes
from wnchl.codegen.generate import (
    CModel,
    CSources,
    generate,
    layout,
    render_arduino,
    render_cmake,
)
from wnchl.errors import WnchlError
from wnchl.fixedpoint.cdata import cdata
from wnchl.models.bounds import OBS_BOUND, check_rules
from wnchl.models.nchl import initial_weights
from wnchl.policyfile import as_path
from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, DTYPES, FIXED_ACTIVATION_DTYPES, MODELS

if TYPE_CHECKING:
    from wnchl.policy import Policy
    from wnchl.tasks.base import Task
    from wnchl.tasks.signals import Signal

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary".split()
)
# A header named like a standard one would shadow it in a user's include path.
_STD_HEADERS = frozenset(
    "assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal "
    "stdarg stdbool stddef stdint stdio stdlib string tgmath time wchar wctype "
    "wnchl_math".split()
)
_RUNTIME_FILES = frozenset(("wnchl_target", "startup", "size_main", "firmware", "simavr_run"))
# The kernel's macro prefix and the stems of its headers (wnchl_kernel_float.h, ...).
_RUNTIME_NAMES = frozenset(
    ("wnchl", "wnchl_kernel_float", "wnchl_kernel_fixed", "wnchl_math", "wnchl_target")
)
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class ExportError(WnchlError):
    """A policy or option that cannot be exported."""


def check_name(name: str) -> str:
    """Accept ``name`` as the C prefix and file stem, or raise ExportError."""
    if not isinstance(name, str) or not _IDENT.match(name):
        raise ExportError(
            f"name {name!r} is not a C identifier (letters, digits, _; no leading digit)"
        )
    if name in _C_KEYWORDS:
        raise ExportError(f"name {name!r} is a C keyword")
    if name.startswith("__") or (name[0] == "_" and len(name) > 1 and name[1].isupper()):
        raise ExportError(f"name {name!r} is reserved in C (leading __ or _ + capital)")
    if name.lower() in _STD_HEADERS:
        raise ExportError(f"name {name!r} would shadow the header <{name}.h>")
    if name.lower() in _RUNTIME_NAMES:
        # `--name wnchl` redefined the kernel's WNCHL_N_IN; `--name wnchl_kernel_float`
        # replaced the kernel's own header.
        raise ExportError(
            f"name {name!r} belongs to the C runtime (its WNCHL_ macros or a header of "
            "c_runtime/); choose another, e.g. ctrl_" + name
        )
    if name.lower() in _RUNTIME_FILES:
        raise ExportError(f"name {name!r} collides with a runtime file of target builds")
    if len(name) > 48:
        raise ExportError(f"name {name!r} is longer than 48 characters")
    return name


def to_cmodel(
    policy: Policy,
    *,
    name: str = "policy",
    dtype: str = "float32",
    model: str | None = None,
    mw: int | None = None,
    variant: str = "lowrank",
    activation_dtype: str | None = None,
    arithmetic: str = "float",
) -> CModel:
    """Validate ``policy`` (optionally converted to ``model`` / ``mw``) for export.

    Args:
        policy: a :class:`wnchl.Policy`.
        name: C prefix and file stem (``NAME_step``, ``NAME.h``).
        dtype: ``"float32"`` (microcontrollers) or ``"float64"`` (host, bit-level checks).
        model: convert first (``"wnchl"`` ↔ ``"nchl"``, same rules), or None.
        mw: window length for a WNcHL export (overrides the policy's).
        variant: ``"lowrank"`` (the export) or ``"naive"`` (WNcHL benchmark baseline).
        activation_dtype: stored activations ``"float"``, ``"int16"`` (Q15) or ``"int8"``
            (Q7); the Python twin is ``policy.controller(activation_dtype=...)``. Default
            "float", or "int8" with fixed arithmetic.
        arithmetic: ``"float"`` or ``"fixed"`` (integer arithmetic; float32 interface;
            the Python twin is ``policy.controller(arithmetic="fixed", ...)``).
    """
    check_name(name)
    if arithmetic not in ARITHMETICS:
        raise ExportError(f"arithmetic must be one of {', '.join(ARITHMETICS)}, got {arithmetic!r}")
    if activation_dtype is None:
        activation_dtype = FIXED_ACTIVATION_DTYPES[0] if arithmetic == "fixed" else "float"
    if arithmetic == "fixed":
        if activation_dtype not in FIXED_ACTIVATION_DTYPES:
            raise ExportError(
                "fixed arithmetic stores activations as int8 or int16 (Q7 / Q15), "
                f"not {activation_dtype!r}"
            )
        if dtype != "float32":
            raise ExportError(
                "a fixed-point export takes float32 observations and returns float32 actions "
                f"(--dtype float32), not {dtype}"
            )
        if variant != "lowrank":
            raise ExportError("the naive variant is a float benchmark baseline only")
    if activation_dtype not in ACTIVATION_DTYPES:
        raise ExportError(
            f"activation dtype must be one of {', '.join(ACTIVATION_DTYPES)}, "
            f"got {activation_dtype!r}"
        )
    if activation_dtype != "float" and variant == "naive":
        raise ExportError("the naive variant keeps float activations only")
    if dtype not in DTYPES:
        raise ExportError(f"dtype must be one of {', '.join(DTYPES)}, got {dtype!r}")
    if getattr(policy, "model", None) not in MODELS:
        raise ExportError(
            f"cannot export model {getattr(policy, 'model', None)!r} "
            f"(supported: {', '.join(MODELS)})"
        )
    if model is not None and model not in MODELS:
        raise ExportError(f"cannot export model {model!r} (supported: {', '.join(MODELS)})")
    target = model or policy.model
    if mw is not None and target != "wnchl":
        raise ExportError(f"--mw only applies to a wnchl export, not {target}")
    if target != policy.model or (mw is not None and mw != policy.mw):
        if target == "wnchl" and mw is None and policy.mw is None:
            raise ExportError("a wnchl export needs a window length (--mw)")
        policy = policy.with_model(target, mw=mw)
    rules = np.asarray(policy.rules, dtype=np.float64)
    try:  # the Python side's refusal (wnchl.models.bounds), in the same words
        check_rules(rules)
    except WnchlError as exc:
        raise ExportError(f"policy has {exc}; refusing to export") from None
    w0 = None
    if policy.model != "wnchl" and policy.w0 != "zeros":
        w0 = initial_weights(tuple(policy.sizes), policy.w0, policy.seed)
    fixed = None
    if arithmetic == "fixed":
        fixed = cdata(
            policy.model,
            tuple(int(s) for s in policy.sizes),
            rules,
            activation_dtype=activation_dtype,
            mw=policy.mw,
            w0=w0,
        )
    source = f"{policy.model} policy, sizes {'-'.join(map(str, policy.sizes))}"
    if getattr(policy, "task", None):
        source += f", task {policy.task}"
    if policy.model == "wnchl":
        source += f", M_w {policy.mw}"
    if w0 is not None:
        source += f", W0 {policy.w0} seed {policy.seed}"
    return CModel(
        name=name,
        model=policy.model,
        sizes=tuple(int(s) for s in policy.sizes),
        rules=rules,
        dtype=dtype,
        mw=policy.mw if policy.model == "wnchl" else None,
        input_activation=policy.input_activation,
        w0=w0,
        variant=variant,
        source=source,
        version=wnchl.__version__,
        activation_dtype=activation_dtype,
        arithmetic=arithmetic,
        fixed=fixed,
        obs_bound=OBS_BOUND,
    )


@dataclass(frozen=True)
class MemoryReport:
    """How much memory the exported controller takes (bytes unless named *_values).

    rule_*: the ``static const`` tables (flash on a microcontroller).
    state_bytes: ``sizeof(NAME_state_t)`` measured on the host (None without a
    compiler); state_bytes_expected: the same from the layout (values × size).
    analytic_min_*: rules as stored (only effective entries) + the plastic memory
    (WNcHL: the M_w·N window; HL/NcHL: the W weights); excludes the N-value scratch.
    paper_*: docs/models.md's "memory to store" count (HL W+5W, NcHL W+5N, WNcHL 5N+M_w·N)
    at this export's value size, to compare with the paper's kB figures.
    host_text/data/bss: the compiled object (``size``; text includes the rule table).
    """

    name: str
    model: str
    dtype: str
    sizes: tuple[int, ...]
    mw: int | None
    bytes_per_value: int
    n_neurons: int
    n_synapses: int
    rule_values: int
    rule_bytes: int
    state_values: int
    window_values: int
    scratch_values: int
    weight_values: int
    state_bytes_expected: int
    state_bytes: int | None
    stack_values: int
    analytic_min_values: int
    analytic_min_bytes: int
    paper_values: int
    paper_bytes: int
    host_text: int | None
    host_data: int | None
    host_bss: int | None
    note: str = ""
    activation_dtype: str = "float"
    arithmetic: str = "float"

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sizes"] = list(self.sizes)
        return d

    def to_text(self) -> str:
        kb = 1000.0
        adt = self.activation_dtype
        lines = [
            f"memory report: {self.name} ({self.model}, {'-'.join(map(str, self.sizes))}, "
            f"{self.dtype}{f', M_w = {self.mw}' if self.mw else ''}"
            f"{f', activations {adt}' if adt != 'float' else ''}"
            f"{', integer fixed point' if self.arithmetic == 'fixed' else ''})",
            f"  rules (const, flash) : {self.rule_values:>8} values = {self.rule_bytes:>9} B",
            f"  state (RAM, sizeof)  : {self.state_values:>8} values = "
            f"{self.state_bytes if self.state_bytes is not None else '?':>9} B"
            f"  [window {self.window_values}, weights {self.weight_values}, "
            f"scratch {self.scratch_values}]",
            f"  step stack locals    : {self.stack_values:>8} values",
            f"  analytic minimum     : {self.analytic_min_values:>8} values = "
            f"{self.analytic_min_bytes / kb:9.2f} kB",
            f"  paper's count        : {self.paper_values:>8} values = "
            f"{self.paper_bytes / kb:9.2f} kB",
        ]
        if self.host_text is not None:
            lines.append(
                f"  host object          : text {self.host_text} B, data {self.host_data} B, "
                f"bss {self.host_bss} B"
            )
        if self.note:
            lines.append(f"  note: {self.note}")
        return "\n".join(lines)


def memory_report(cm: CModel, src: CSources | None = None, *, measure: bool = True) -> MemoryReport:
    """The memory report of an export; ``measure`` compiles it to read sizeof and ``size``."""
    src = src or generate(cm)
    lay = layout(cm)
    bpv = 4 if cm.dtype == "float32" else 8
    sizes = tuple(cm.sizes)
    n, w = lay.n_neurons, lay.n_synapses
    plastic = lay.window_values if cm.model == "wnchl" else lay.weight_values
    rule_min = lay.rule_values - (w if cm.w0 is not None else 0)
    mw = int(cm.mw or 0)
    paper = {"hl": w + 5 * w, "nchl": w + 5 * n, "wnchl": 5 * n + mw * n}[cm.model]
    act_bytes = {"int8": 1, "int16": 2}.get(cm.activation_dtype)
    rule_bytes = lay.rule_values * bpv
    min_bytes = (rule_min + plastic) * bpv
    if cm.arithmetic == "fixed" and cm.fixed is not None:
        # integer tables: rules of the activation width, W⁰ int32; window in that width too
        rule_bytes = int(cm.fixed["rule_bytes"])
        w0_bytes = 4 * w if cm.w0 is not None else 0
        plastic_bpv = act_bytes if cm.model == "wnchl" else 4
        min_bytes = rule_bytes - w0_bytes + plastic * int(plastic_bpv or bpv)
    state_bytes = text = data = bss = None
    note = ""
    if measure:
        try:
            state_bytes = load_library(cm, src).state_size
            obj = build(
                dict(src.files),
                [f"{cm.name}.c"],
                kind="object",
                output=f"{cm.name}.o",
                flags=STRICT + OPT,
            )
            sizes_ = object_sizes(obj)
            text, data, bss = sizes_["text"], sizes_["data"], sizes_["bss"]
        except BuildError as exc:
            note = f"not measured: {exc}"
    return MemoryReport(
        name=cm.name,
        model=cm.model,
        dtype=cm.dtype,
        sizes=sizes,
        mw=cm.mw,
        bytes_per_value=bpv,
        n_neurons=n,
        n_synapses=w,
        rule_values=lay.rule_values,
        rule_bytes=rule_bytes,
        state_values=lay.state_values,
        window_values=lay.window_values,
        scratch_values=lay.scratch_values,
        weight_values=lay.weight_values,
        state_bytes_expected=lay.state_bytes(bpv, act_bytes=act_bytes),
        state_bytes=state_bytes,
        stack_values=lay.stack_values,
        analytic_min_values=rule_min + plastic,
        analytic_min_bytes=min_bytes,
        paper_values=paper,
        paper_bytes=paper * bpv,
        host_text=text,
        host_data=data,
        host_bss=bss,
        note=note,
        activation_dtype=cm.activation_dtype,
        arithmetic=cm.arithmetic,
    )


@dataclass(frozen=True)
class ExportResult:
    cmodel: CModel
    sources: CSources
    paths: list[Path]
    memory: MemoryReport


def export_policy(
    policy: Policy,
    out_dir: str | Path,
    *,
    name: str = "policy",
    dtype: str = "float32",
    model: str | None = None,
    mw: int | None = None,
    measure: bool = True,
    activation_dtype: str | None = None,
    arithmetic: str = "float",
) -> ExportResult:
    """Write the C export of ``policy`` into ``out_dir`` and return files + memory report."""
    cm = to_cmodel(
        policy,
        name=name,
        dtype=dtype,
        model=model,
        mw=mw,
        activation_dtype=activation_dtype,
        arithmetic=arithmetic,
    )
    src = generate(cm)
    out = as_path(out_dir, "out_dir")
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fname, text in {**src.files, **render_cmake(cm)}.items():
        p = out / fname
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
        paths.append(p)
    mem = memory_report(cm, src, measure=measure)
    pj = out / f"{name}.memory.json"
    pj.write_text(json.dumps(mem.as_dict(), indent=2) + "\n", encoding="utf-8")
    pt = out / f"{name}.memory.txt"
    pt.write_text(mem.to_text() + "\n", encoding="utf-8")
    paths += [pj, pt]
    return ExportResult(cmodel=cm, sources=src, paths=paths, memory=mem)


def export_arduino(
    cm: CModel,
    out_dir: str | Path,
    *,
    period_ms: int = 16,
    task: Task | None = None,
    board: str = "uno",
) -> list[Path]:
    """Write the Arduino / PlatformIO library ``out_dir/NAME/`` and return the files written.

    ``library.properties``, ``library.json``, ``keywords.txt``, ``README.md``, ``src/``
    (the generated C and its runtime headers) and ``examples/NAME/NAME.ino``, which reads
    every input as ``task`` scales it and maps every action onto its actuator (a task
    that does not describe its signals, or none, gives index-only ones), calling
    ``NAME_step`` every ``period_ms``. ``board`` (:data:`wnchl.targets.boards.BOARDS`)
    is the board the README's memory line is about.
    """
    from wnchl.targets.boards import board_fit
    from wnchl.tasks.signals import describe, generic

    n_in, n_out = int(cm.sizes[0]), int(cm.sizes[-1])
    if task is not None:
        inputs, outputs = task.signals()
    else:
        inputs, outputs = generic(n_in, "input"), generic(n_out, "output")
    if (len(inputs), len(outputs)) != (n_in, n_out):
        raise ExportError(
            f"task {getattr(task, 'name', '?')} has {len(inputs)} inputs / {len(outputs)} "
            f"outputs, the controller {n_in} / {n_out}"
        )
    files = render_arduino(
        cm,
        period_ms=period_ms,
        inputs=[_signal_row(s, "input") for s in inputs],
        outputs=[_signal_row(s, "output") for s in outputs],
        task=task.name if task is not None else "",
        inputs_table=describe(inputs, "input"),
        outputs_table=describe(outputs, "output"),
        board_line=board_fit(cm, board).line(),
    )
    root = Path(out_dir) / cm.name
    paths = []
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
        paths.append(p)
    return paths


def _c_float(v: float) -> str:
    text = repr(float(v))
    return (text if ("." in text or "e" in text) else text + ".0") + "f"


def _signal_row(s: Signal, kind: str) -> dict[str, Any]:
    """A Signal as the Arduino templates use it (plain text and C expressions)."""
    from wnchl.tasks.signals import to_c

    finite = math.isfinite(s.low) and math.isfinite(s.high)
    rng = f"[{s.low:g}, {s.high:g}]" if finite else "unbounded"
    return dict(
        name=s.name,
        what=s.what.replace("*/", "* /"),
        unit=s.unit,
        scale=s.scale,
        c_scale=to_c(s.scale),
        clip=finite and kind == "input",
        low_c=_c_float(s.low) if finite else "",
        high_c=_c_float(s.high) if finite else "",
        range=rng,
        neutral_c=_c_float(s.neutral),
    )


def c_controller(
    policy: Policy,
    *,
    dtype: str = "float64",
    name: str = "policy",
    model: str | None = None,
    mw: int | None = None,
    variant: str = "lowrank",
    activation_dtype: str | None = None,
    arithmetic: str = "float",
) -> CController:
    """Export ``policy``, compile it on the host and return a fresh C controller.

    Fixed arithmetic always has a float32 interface (``dtype`` is then ignored).
    """
    cm = to_cmodel(
        policy,
        name=name,
        dtype="float32" if arithmetic == "fixed" else dtype,
        model=model,
        mw=mw,
        variant=variant,
        activation_dtype=activation_dtype,
        arithmetic=arithmetic,
    )
    return load_library(cm).controller()
