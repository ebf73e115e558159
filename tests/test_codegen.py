"""Generated C vs the naive reference models and the Python models, plus export checks."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from naive import NaiveHL, NaiveNcHL, NaiveWNcHL
from sanitized import require_sanitizers
from wnchl.codegen.generate import generate, render_driver

import wnchl
from wnchl.cbridge import OPT, SANITIZE, STRICT, build, load_library
from wnchl.checks.compare import ACTION_ABS
from wnchl.errors import WnchlError
from wnchl.export import ExportError, c_controller, check_name, export_policy, to_cmodel
from wnchl.models.nchl import initial_weights

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="needs a host C compiler (gcc)",
)


def random_policy(rng: np.random.Generator, model: str, *, sizes=None, mw=None, **kw):
    if sizes is None:
        sizes = tuple(int(s) for s in rng.integers(1, 7, size=int(rng.integers(2, 5))))
    net = wnchl.nets.Net(sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    rules = rng.uniform(-1, 1, size=(rows, 5))
    if model == "wnchl" and mw is None:
        mw = int(rng.integers(1, 5))
    return wnchl.make_policy(model, sizes, rules, mw=mw if model == "wnchl" else None, **kw)


def naive_for(p):
    w0 = initial_weights(p.sizes, p.w0, p.seed) if p.model != "wnchl" else None
    if p.model == "wnchl":
        return NaiveWNcHL(p.sizes, p.rules, p.mw, input_activation=p.input_activation)
    if p.model == "nchl":
        return NaiveNcHL(p.sizes, p.rules, w0=w0, input_activation=p.input_activation)
    ref = NaiveHL(p.sizes, p.rules, input_activation=p.input_activation)
    if p.w0 != "zeros":
        ref.reset = lambda: setattr(ref, "w", [x.tolist() for x in w0])  # NaiveHL has no w0
    return ref


def obs_stream(rng, n_in, t):
    return rng.normal(scale=2.0, size=(t, n_in))


CASES = [(model, seed) for model in ("wnchl", "nchl", "hl") for seed in range(4)]


@pytest.mark.parametrize("model,seed", CASES)
def test_float64_export_matches_naive_and_python(model, seed):
    rng = np.random.default_rng(100 + seed)
    kw = {}
    if seed == 1:
        kw["eta"] = 0.1  # uniform η: stored once
    if seed == 2:
        kw["input_activation"] = "identity"
    if seed == 3 and model != "wnchl":
        kw.update(w0="uniform", seed=7)
    p = random_policy(rng, model, **kw)
    c = c_controller(p, dtype="float64", name=f"m64_{model}_{seed}")
    py = p.controller(np.float64)
    ref = naive_for(p)
    for ctrl in (c, py, ref):
        ctrl.reset()
    worst_py = worst_ref = 0.0
    for o in obs_stream(rng, p.sizes[0], 25):
        a_c = c.step(o)
        worst_py = max(worst_py, np.abs(a_c - py.step(o)).max())
        worst_ref = max(worst_ref, np.abs(a_c - ref.step(o)).max())
    assert worst_py <= 1e-9
    assert worst_ref <= 1e-9
    # activations of every layer are exposed like the Python controller's
    for a, b in zip(c.activations, py.activations, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)


FLOAT32_BOUND = ACTION_ABS["float32"]  # see wnchl.checks.compare: ε ≈ 6e-8, ~25 steps


TANH_ALL_C = """#include <stddef.h>
#include "wnchl_math.h"
void tanh_all(const float *restrict x, float *restrict y, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        y[i] = wnchl_tanh_f32(x[i]);
    }
}
"""


def _c_tanh32(extra: tuple[str, ...] = ()):
    import cffi
    from wnchl.c_runtime import read

    files = {"tanh_all.c": TANH_ALL_C, "wnchl_math.h": read("wnchl_math.h")}
    so = build(files, ["tanh_all.c"], kind="shared", output="libt32.so", flags=STRICT + OPT + extra)
    ffi = cffi.FFI()
    ffi.cdef("void tanh_all(const float *x, float *y, size_t n);")
    lib = ffi.dlopen(str(so))

    def run(x):
        x = np.ascontiguousarray(x, dtype=np.float32)
        y = np.empty_like(x)
        lib.tanh_all(ffi.from_buffer("float[]", x), ffi.from_buffer("float[]", y), x.size)
        return y

    return run


def test_c_tanh32_accuracy_and_forms():
    """wnchl_tanh_f32 (no libm): within 1.6 ulp of float64 tanh on every 61st float in
    [2^-14, 9.5] (tools/tanh32.py checks them all), odd, exact at the edges, and its
    vector-CPU form (bit masks) gives the bits of the scalar-CPU form on any input."""
    tanh, scalar = _c_tanh32(), _c_tanh32(("-DWNCHL_TANH_SCALAR",))
    lo, hi = np.array([2.0**-14, 9.5], dtype=np.float32).view(np.int32)
    x = np.arange(lo, hi, 61, dtype=np.int32).view(np.float32)
    want = np.tanh(x.astype(np.float64))
    ulp = np.spacing(want.astype(np.float32)).astype(np.float64)
    err = np.abs(tanh(x).astype(np.float64) - want) / ulp
    assert err.max() <= 1.6
    assert 0.5 < err.max()  # the measure sees the approximation error (it is not vacuous)
    assert np.array_equal(tanh(-x), -tanh(x))
    edge = np.array([0.0, -0.0, 1e-40, -1e-40, 2.0**-13, np.inf, -np.inf, 9.02, 3e38, -3e38])
    got = tanh(edge)
    want = np.array([0, -0.0, 1e-40, -1e-40, 2.0**-13, 1, -1, 1, 1, -1], dtype=np.float32)
    assert np.array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(edge))
    assert np.isnan(tanh(np.array([np.nan, -np.nan]))).all()
    bits = (np.arange(2**20, dtype=np.uint64) * 4093 % 2**32).astype(np.uint32).view(np.float32)
    a, b = tanh(bits), scalar(bits)
    assert np.array_equal(a.view(np.uint32)[~np.isnan(a)], b.view(np.uint32)[~np.isnan(a)])
    assert np.array_equal(np.isnan(a), np.isnan(b))


@pytest.mark.parametrize("model", ["wnchl", "nchl", "hl"])
def test_float32_export_within_bound(model):
    rng = np.random.default_rng(7)
    p = random_policy(rng, model, sizes=(6, 9, 5, 3), mw=2)
    c = c_controller(p, dtype="float32", name=f"m32_{model}")
    py32, py64 = p.controller(np.float32), p.controller(np.float64)
    worst32 = worst64 = 0.0
    for o in obs_stream(rng, 6, 25):
        a = c.step(o)
        assert a.dtype == np.float32
        worst32 = max(worst32, np.abs(a - py32.step(o)).max())
        worst64 = max(worst64, np.abs(a.astype(float) - py64.step(o)).max())
    assert worst32 <= FLOAT32_BOUND
    assert worst64 <= FLOAT32_BOUND
    assert worst64 > 0  # it really computed in float32


# (model, switch, value on, sizes, M_w): the kernel's loop-layout switches
SWITCHES = [
    ("nchl", "WNCHL_JAM", 1, (7, 10, 5, 3), None),
    ("hl", "WNCHL_JAM", 1, (7, 10, 5, 3), None),
    ("wnchl", "WNCHL_TANH_PASS", 1, (7, 10, 5, 3), 3),
    ("wnchl", "WNCHL_PRE_BY_SLOT", 1, (7, 10, 5, 3), 6),  # a block of 4 slots and 2 more
    ("wnchl", "WNCHL_POST_BLOCK", 16, (6, 37, 16, 3), 20),  # full blocks and a tail
    ("wnchl", "WNCHL_TANH_PASS", 1, (6, 37, 16, 3), 20),  # with the post blocks
]


@pytest.mark.parametrize("model,macro,value,sizes,mw", SWITCHES)
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_speed_switches_change_no_bit(model, macro, value, sizes, mw, dtype):
    """The kernel's speed switches change loads and loop order, not arithmetic: with a
    switch off, every action and every layer's activations are the same bits. JAM: 4 / 2
    rows of W per pass in HL / NcHL (7 and 5 rows take the single-row tail); TANH_PASS:
    WNcHL's tanh in its own pass; PRE_BY_SLOT: the pre sums slot by slot; POST_BLOCK:
    post neurons in blocks of 16 with the slots inside (37 = 2 blocks + a tail)."""
    rng = np.random.default_rng(11)
    kw = {"mw": mw} if model == "wnchl" else {"w0": "uniform", "seed": 2}
    p = random_policy(rng, model, sizes=sizes, **kw)
    cm = to_cmodel(p, name=f"sw_{model}", dtype=dtype)
    on = load_library(cm, flags=STRICT + OPT + (f"-D{macro}={value}",))
    off = load_library(cm, flags=STRICT + OPT + (f"-D{macro}=0",))
    assert on.path.read_bytes() != off.path.read_bytes()  # the switch changed the code
    a, b = on.controller(), off.controller()
    py = p.controller(np.float64)
    worst = 0.0
    for o in obs_stream(rng, sizes[0], 2 * (mw or 10)):  # past a full window
        act = a.step(o)
        assert act.tobytes() == b.step(o).tobytes()
        for x, y in zip(a.activations, b.activations, strict=True):
            assert x.tobytes() == y.tobytes()
        worst = max(worst, float(np.abs(act - py.step(o)).max()))
    assert worst <= (1e-9 if dtype == "float64" else FLOAT32_BOUND)


def test_naive_variant_equals_lowrank_and_long_window_equals_nchl():
    rng = np.random.default_rng(3)
    sizes = (5, 7, 4)
    rules = rng.uniform(-1, 1, size=(16, 5))
    t = 12
    pw = wnchl.make_policy("wnchl", sizes, rules, mw=t)
    pn = wnchl.make_policy("nchl", sizes, rules)
    low = c_controller(pw, dtype="float64", name="inv_low")
    naive = c_controller(pw, dtype="float64", name="inv_naive", variant="naive")
    nchl = c_controller(pn, dtype="float64", name="inv_nchl")
    for o in obs_stream(rng, 5, t):
        a = low.step(o)
        np.testing.assert_allclose(a, naive.step(o), atol=1e-12)
        # docs/models.md invariant: M_w >= T makes WNcHL equal NcHL with W0 = 0
        np.testing.assert_allclose(a, nchl.step(o), atol=1e-9)


def test_several_instances_are_independent_and_reset():
    rng = np.random.default_rng(4)
    p = random_policy(rng, "wnchl", sizes=(4, 5, 2), mw=3)
    lib = load_library(to_cmodel(p, name="inst", dtype="float64"))
    c1, c2 = lib.controller(), lib.controller()
    obs = obs_stream(rng, 4, 10)
    first = [c1.step(o) for o in obs]
    c2.step(obs[0] * 3)  # a different history on the other instance
    c2.reset()
    np.testing.assert_array_equal(np.array([c2.step(o) for o in obs]), np.array(first))
    c1.reset()
    np.testing.assert_array_equal(np.array([c1.step(o) for o in obs]), np.array(first))


def test_nonfinite_observations_are_zero_and_counted():
    rng = np.random.default_rng(5)
    p = random_policy(rng, "wnchl", sizes=(4, 6, 3), mw=2)
    c, c_ref = (c_controller(p, dtype=d, name=f"nf_{d}") for d in ("float32", "float32"))
    for _ in range(6):
        o = rng.normal(size=4)
        bad = o.copy()
        bad[1], bad[3] = np.nan, -np.inf
        clean = o.copy()
        clean[[1, 3]] = 0.0
        np.testing.assert_array_equal(c.step(bad), c_ref.step(clean))
        assert c.last_nonfinite == 2 and c_ref.last_nonfinite == 0
    assert c.nonfinite_total == 12
    with pytest.raises(WnchlError, match="shape"):
        c.step(np.zeros(5))


def _array_dims(text: str) -> list[int]:
    return [int(d) for d in re.findall(r"\[(\d+)u?\]", text)]


def test_memory_report_wnchl_ant_high_is_analytic():
    sizes = (28, 256, 128, 8)
    n, w = sum(sizes), 28 * 256 + 256 * 128 + 128 * 8
    rules = np.random.default_rng(6).uniform(-1, 1, size=(n, 5))
    p = wnchl.make_policy("wnchl", sizes, rules, mw=2)
    cm = to_cmodel(p, name="anthigh", dtype="float32")
    src = generate(cm)
    from wnchl.export import memory_report

    mem = memory_report(cm, src)
    assert mem.state_bytes == mem.state_bytes_expected == (2 * n + n) * 4 + 2 * 2
    assert mem.window_values == 2 * n and mem.scratch_values == n and mem.weight_values == 0
    assert mem.rule_values == 5 * n - 28 - 8  # only effective entries are stored
    assert mem.rule_bytes == mem.rule_values * 4
    assert mem.analytic_min_values == 5 * n - 36 + 2 * n
    assert mem.paper_values == 5 * n + 2 * n and round(mem.paper_bytes / 1000) == 12  # ≈ 11 kB
    # nothing W-sized anywhere: not in the state, the tables or any local array
    assert mem.rule_bytes <= mem.host_text < mem.rule_bytes + 16_000 < w * 4
    assert mem.host_data == 0 and mem.host_bss == 0  # all state lives in the caller's struct
    assert max(_array_dims(src.source + src.header)) <= n
    nchl = memory_report(to_cmodel(p.with_model("nchl"), name="anthigh_n", dtype="float32"))
    assert nchl.state_bytes == (w + n) * 4
    assert round(nchl.paper_bytes / 1000) == 172  # the paper's ≈ 170 kB


def test_strict_flags_no_vla_bounded_stack(tmp_path):
    rng = np.random.default_rng(8)
    for model in ("wnchl", "nchl", "hl"):
        p = random_policy(rng, model, sizes=(8, 12, 4), mw=3)
        src = generate(to_cmodel(p, name=f"lint_{model}", dtype="float32"))
        assert "Generated by wnchl" in src.source + src.header
        assert not any("malloc(" in text for text in src.files.values())
        flags = STRICT + (
            "-O2",
            "-Wvla",
            "-Wstack-usage=512",
            "-Wconversion",
            "-Wshadow",
            "-pedantic",
        )
        build(dict(src.files), [f"lint_{model}.c"], kind="object", output="x.o", flags=flags)


def _code_lines(text: str) -> list[str]:
    """Lines that are not only numbers (the bodies of the constant tables)."""
    return [
        ln for ln in text.splitlines() if not re.fullmatch(r"\s*(-?[0-9][-0-9.e+]*f?,?\s*)+", ln)
    ]


@pytest.mark.parametrize("model", ["wnchl", "nchl", "hl"])
def test_generated_c_grows_by_a_call_per_layer(model):
    # The layer body is written once, in c_runtime/wnchl_kernel_float.h; NAME.c holds the
    # tables and one call per layer (forward, and update for HL / NcHL), nothing more.
    rng = np.random.default_rng(12)

    def export(depth: int):
        sizes = (6,) + (9,) * (depth - 1) + (3,)
        return generate(to_cmodel(random_policy(rng, model, sizes=sizes, mw=2), name="flat"))

    three, six = export(3), export(6)
    calls = 1 if model == "wnchl" else 2
    assert len(_code_lines(six.source)) - len(_code_lines(three.source)) == 3 * calls
    assert len(six.header.splitlines()) == len(three.header.splitlines())
    assert six.source.count("wnchl_forward(s,") == 6


def test_index_type_follows_the_largest_index():
    rng = np.random.default_rng(13)
    small = generate(to_cmodel(random_policy(rng, "nchl", sizes=(4, 5, 3)), name="idx16"))
    assert "#define WNCHL_INDEX uint_fast16_t" in small.source
    sizes = (300, 250, 10)  # W = 77 500 synapses: indices past 2^16
    big = wnchl.make_policy("nchl", sizes, rng.uniform(-1, 1, (560, 5)) * 0.1)
    cm = to_cmodel(big, name="idx32", dtype="float64")
    assert "#define WNCHL_INDEX uint_fast32_t" in generate(cm).source
    c, py = load_library(cm).controller(), big.controller(np.float64)
    for o in obs_stream(rng, 300, 3):
        np.testing.assert_allclose(c.step(o), py.step(o), rtol=0, atol=1e-9)
    # WNcHL of the same sizes stores no weights: N = 560 needs 16 bits only
    windowed = to_cmodel(big.with_model("wnchl", mw=2), name="idx16w")
    assert "#define WNCHL_INDEX uint_fast16_t" in generate(windowed).source


def test_header_starts_with_stdint_and_tests_are_explicit():
    from wnchl.c_runtime import RUNTIME_HEADERS
    from wnchl.c_runtime import read as read_runtime

    rng = np.random.default_rng(14)
    src = generate(to_cmodel(random_policy(rng, "wnchl", sizes=(4, 5, 3), mw=2), name="hdr"))
    includes = re.findall(r"#include\s+[<\"]([\w.]+)[>\"]", src.header)
    assert includes == ["stdint.h"]
    assert src.header.index("#include <stdint.h>") < src.header.index("#define HDR_N_IN")
    # MISRA C:2012 rule 14.4: isfinite() returns int, so it is compared, not used as a bool
    for name in RUNTIME_HEADERS:
        text = read_runtime(name)
        assert "isfinite(" not in text or "isfinite(x) != 0" in text
        assert not re.search(r"if \(isfinite\([^)]*\)\)", text)


def test_output_is_deterministic(tmp_path):
    # Two fresh processes (different hash seeds, clocks, dict histories) must write the
    # same bytes: generated files carry no dates, paths or set-ordered content.
    rng = np.random.default_rng(9)
    path = random_policy(rng, "wnchl", sizes=(3, 4, 2), mw=2).save(tmp_path / "p.policy")
    outs = []
    for k, hashseed in enumerate(("1", "2")):
        out = tmp_path / f"out{k}"
        env = {**os.environ, "PYTHONHASHSEED": hashseed}
        subprocess.run(
            [
                sys.executable,
                "-m",
                "wnchl.cli",
                "export",
                str(path),
                "--out",
                str(out),
                "--name",
                "det",
                "--no-measure",
            ],
            check=True,
            env=env,
            capture_output=True,
        )
        outs.append(
            {f.name: f.read_bytes() for f in sorted(out.iterdir()) if f.suffix in (".c", ".h")}
        )
    assert outs[0] == outs[1] and "det.c" in outs[0]


@pytest.mark.slow
def test_sanitizer_driver_matches_python():
    require_sanitizers()
    rng = np.random.default_rng(10)
    for model, dtype, sizes, mw in (
        ("wnchl", "float64", (5, 6, 3), 3),
        ("nchl", "float64", (5, 6, 3), None),
        ("hl", "float32", (5, 6, 3), None),
        ("wnchl", "float32", (5, 6, 3), 3),
        ("wnchl", "float64", (5, 21, 3), 18),  # the host's large-window loops
    ):
        p = random_policy(rng, model, sizes=sizes, mw=mw)
        cm = to_cmodel(p, name=f"san_{model}_{dtype}_{mw}", dtype=dtype)
        files = dict(generate(cm).files)
        files["driver.c"] = render_driver(cm)
        exe = build(
            files,
            [f"{cm.name}.c", "driver.c"],
            kind="exe",
            output="driver",
            flags=SANITIZE + STRICT,
        )
        real = np.float32 if dtype == "float32" else np.float64
        t = 20
        obs = obs_stream(rng, 5, t).astype(real)
        obs[4, 2] = np.nan
        obs[9, 0] = np.inf
        stdin = np.uint32(t).tobytes() + obs.tobytes()
        res = subprocess.run([str(exe)], input=stdin, capture_output=True, check=False)
        assert res.returncode == 0, res.stderr.decode()[-2000:]
        acts = np.frombuffer(res.stdout[: t * 3 * obs.itemsize], dtype=real).reshape(t, 3)
        codes = np.frombuffer(res.stdout[t * 3 * obs.itemsize :], dtype=np.int32)
        assert codes.tolist() == [1 if i in (4, 9) else 0 for i in range(t)]
        py = p.controller(real)
        clean = np.where(np.isfinite(obs), obs, 0)
        want = np.array([py.step(o) for o in clean])
        tol = 1e-9 if dtype == "float64" else FLOAT32_BOUND
        assert np.abs(acts.astype(float) - want).max() <= tol


@pytest.mark.parametrize(
    "name,msg",
    [
        ("1abc", "not a C identifier"),
        ("my-ctrl", "not a C identifier"),
        ("int", "C keyword"),
        ("__x", "reserved"),
        ("math", "shadow"),
        ("", "not a C identifier"),
    ],
)
def test_bad_names_refused(name, msg):
    with pytest.raises(ExportError, match=msg):
        check_name(name)


def test_bad_policies_refused(tmp_path):
    sizes = (3, 4, 2)
    rules = np.zeros((9, 5))
    rules[4, 3] = np.nan
    bad = wnchl.make_policy("nchl", sizes, np.nan_to_num(rules))
    object.__setattr__(bad, "rules", rules)  # what a corrupt file would carry
    msg = r"1 non-finite rule value\(s\) \(first: row 4, column C, value nan\)"
    with pytest.raises(ExportError, match=msg):
        export_policy(bad, tmp_path / "x")
    huge = wnchl.make_policy("nchl", sizes, np.zeros((9, 5)))
    object.__setattr__(huge, "rules", np.full((9, 5), 1e39))  # make_policy refuses |r| > 1e3
    for dtype in ("float32", "float64"):  # refused as the Python side refuses it, any dtype
        with pytest.raises(ExportError, match=r"45 rule value\(s\) beyond ±1000 .*refusing"):
            to_cmodel(huge, dtype=dtype)

    class Lstm:
        model = "lstm"

    with pytest.raises(ExportError, match="cannot export model 'lstm'"):
        to_cmodel(Lstm())
    ok = wnchl.make_policy("nchl", sizes, np.zeros((9, 5)))
    with pytest.raises(ExportError, match="--mw only applies to a wnchl export"):
        to_cmodel(ok, mw=2)
    with pytest.raises(ExportError, match="needs a window length"):
        to_cmodel(ok, model="wnchl")
    with pytest.raises(ExportError, match="dtype"):
        to_cmodel(ok, dtype="float16")
    assert not (tmp_path / "x").exists()


FIRMWARE = r"""
#include <stdio.h>
#include "ctrl.h"

int main(void)
{
    static ctrl_state_t state;            /* all RAM the controller needs */
    float obs[CTRL_N_IN] = {0}, act[CTRL_N_OUT];
    int t;
    ctrl_init(&state);
    for (t = 0; t < 100; ++t) {
        obs[0] = (float)t * 0.01f;        /* read sensors here */
        if (ctrl_step(&state, obs, act) != 0) { /* a sensor gave NaN/inf */ }
        /* write act[] to the actuators here */
    }
    printf("%.6f\n", (double)act[0]);
    return 0;
}
"""


def test_cli_export_and_firmware_example(tmp_path, capsys):
    from wnchl.cli import main

    rng = np.random.default_rng(11)
    p = random_policy(rng, "nchl", sizes=(3, 5, 2))
    path = p.save(tmp_path / "p.policy")
    out = tmp_path / "export"
    assert (
        main(
            [
                "export",
                str(path),
                "--out",
                str(out),
                "--name",
                "ctrl",
                "--model",
                "wnchl",
                "--mw",
                "2",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "memory report: ctrl (wnchl, 3-5-2, float32, M_w = 2)" in text
    for f in ("ctrl.h", "ctrl.c", "wnchl_math.h", "wnchl_kernel_float.h", "ctrl.memory.json"):
        assert (out / f).exists()
    files = {f.name: f.read_text() for f in out.iterdir() if f.suffix in (".h", ".c")}
    files["main.c"] = FIRMWARE
    exe = build(files, ["main.c", "ctrl.c"], kind="exe", output="fw")
    res = subprocess.run([str(exe)], capture_output=True, text=True, check=True)
    py = p.with_model("wnchl", mw=2).controller(np.float32)
    want = [py.step(np.array([t * 0.01, 0, 0], dtype=np.float32)) for t in range(100)][-1]
    assert abs(float(res.stdout) - float(want[0])) < 1e-5
    assert main(["export", str(path), "--out", str(out), "--name", "int"]) == 2
    assert "is a C keyword" in capsys.readouterr().err


def test_export_and_verify_options_share_one_vocabulary():
    from wnchl.cli import build_parser
    from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, DTYPES, MODELS

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for cmd in ("export", "verify"):
        opts = {a.dest: a for a in sub.choices[cmd]._actions}
        assert tuple(opts["dtype"].choices) == DTYPES
        assert tuple(opts["activation_dtype"].choices) == ACTIVATION_DTYPES
        # None: the arithmetic's own (float, or int8 with --arithmetic fixed)
        assert opts["activation_dtype"].default is None
        assert tuple(opts["arithmetic"].choices) == ARITHMETICS
        assert tuple(opts["model"].choices) == MODELS
