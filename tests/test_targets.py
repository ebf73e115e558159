"""Microcontroller targets: sizes from the real toolchains, fit check, emulator runs.

Every test that needs a cross toolchain or emulator skips with a message naming the
Debian packages when it is missing (CI installs them, see .ci/run).
"""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pytest
from wnchl.c_runtime import read as read_runtime
from wnchl.codegen.generate import layout

import wnchl
from wnchl import targets as T
from wnchl.cbridge import BuildError, build, load_library
from wnchl.checks import on_target
from wnchl.checks.compare import compare_actions
from wnchl.export import to_cmodel


def need(name: str) -> T.Target:
    tg = T.get_target(name)
    try:
        T.require(tg)
    except T.TargetError as exc:
        if os.environ.get("WNCHL_REQUIRE_TOOLCHAINS") == "1":  # set by .ci/run
            pytest.fail(f"toolchain required in CI: {exc}")
        pytest.skip(str(exc))
    return tg


def policy(model: str, sizes=(6, 9, 5, 3), mw=2, seed=0, **kw):
    rng = np.random.default_rng(seed)
    net = wnchl.nets.Net(sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    return wnchl.make_policy(
        model, sizes, rng.uniform(-1, 1, (rows, 5)), mw=mw if model == "wnchl" else None, **kw
    )


def obs_stream(n_in: int, t: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=2.0, size=(t, n_in))


# ----------------------------------------------------------------------- host only


@pytest.mark.parametrize("model", ["wnchl", "nchl", "hl"])
@pytest.mark.parametrize("adt", ["int8", "int16"])
def test_quantised_c_equals_quantised_python_on_host(model, adt):
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("needs a host C compiler (apt-get install gcc)")
    p = policy(model, seed=3)
    obs = obs_stream(6, 60, seed=4)
    for dt in ("float64", "float32"):
        c = load_library(
            to_cmodel(p, name=f"hq_{model}_{adt}_{dt[-2:]}", dtype=dt, activation_dtype=adt)
        ).controller()
        py = p.controller(np.dtype(dt), activation_dtype=adt)
        got = np.array([c.step(o) for o in obs])
        want = np.array([py.step(o) for o in obs])
        lsb = 2.0 ** -(7 if adt == "int8" else 15)
        # every action is a multiple of the LSB: really quantised
        assert np.all(np.abs(got / lsb - np.round(got / lsb)) < 1e-6)
        if dt == "float64":  # same operations in the same precision: bit for bit
            np.testing.assert_array_equal(got, want)
            for a, b in zip(c.activations, py.activations, strict=True):
                np.testing.assert_array_equal(a, b)
        else:  # float32 sums in another order can cross a rounding step
            cmp = compare_actions(got, want, dtype=dt, activation_dtype=adt)
            assert cmp.passed, cmp.failures
    # and quantisation changes the result: the test can tell the formats apart
    ref = np.array([p.controller(np.float64).step(o) for o in obs[:10]])
    assert np.abs(got[:10] - ref).max() > lsb / 4


def test_host_replay_embeds_nonfinite_observations():
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("needs a host C compiler (apt-get install gcc)")
    p = policy("wnchl", seed=8)
    obs = obs_stream(6, 8, seed=9)
    obs[2, 1], obs[5, 0], obs[5, 4] = np.nan, np.inf, -np.inf
    for dt in ("float32", "float64"):
        cm = to_cmodel(p, name=f"nf_{dt}", dtype=dt)
        run = T.run_on_target(cm, "host", obs)
        c = load_library(cm).controller()
        np.testing.assert_array_equal(run.actions, np.array([c.step(o) for o in obs]))
        assert run.nonfinite_steps == 2


def test_quantised_state_is_smaller():
    p = policy("wnchl", sizes=(28, 256, 128, 8), mw=2)
    lay = layout(to_cmodel(p, name="ah"))
    n = 420
    assert lay.state_bytes(4) == (2 * n + n) * 4 + 4  # head and filled are uint16_t
    assert lay.state_bytes(4, act_bytes=1) == (2 * n + n) + 4
    assert lay.state_bytes(4, act_bytes=2) == (2 * n + n) * 2 + 4
    odd = layout(to_cmodel(policy("wnchl", sizes=(3, 4, 2), mw=2), name="odd"))
    assert odd.state_bytes(4, act_bytes=1, packed=True) == 27 + 4  # AVR: no padding
    assert odd.state_bytes(4, act_bytes=1) == 27 + 4 + 1  # elsewhere: to uint16_t


def test_size_parse_classifies_sections():
    text = """fw.elf  :
section           size      addr
.data               16   8388864
.text             7156         0
.bss               264   8388880
.comment            17         0
.note.gnu.avr.deviceinfo     64         0
.debug_info       1234         0
Total             8751
"""
    s = T.parse_size_sysv(text)
    assert (s.text, s.data, s.bss) == (7156, 16, 264)
    assert (s.flash, s.ram) == (7172, 280)


def test_missing_toolchain_names_debian_packages(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(T.TargetError, match="apt-get install gcc-avr avr-libc simavr"):
        T.require(T.get_target("atmega328p"))
    with pytest.raises(T.TargetError, match="unknown target"):
        T.get_target("esp32")


# ----------------------------------------------------------------------- toolchains


def berkeley(tool: str, elf: str) -> tuple[int, int, int]:
    out = subprocess.run(
        [tool, "--format=berkeley", elf], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    text, data, bss = (int(v) for v in out[1].split()[:3])
    return text, data, bss


@pytest.mark.toolchain
@pytest.mark.parametrize("name", ["host", "cortex-m4", "cortex-m0plus", "atmega328p", "atmega2560"])
def test_sizes_match_size_tool_and_state_layout(name):
    tg = need(name)
    # int8 with M_w = 2: 3 x 23 one-byte activations, an odd size (AVR pads nothing)
    for adt, mw in (("float", 3), ("int8", 3), ("int8", 2)):
        cm = to_cmodel(policy("wnchl", mw=mw), name=f"sz_{adt}_{mw}", activation_dtype=adt)
        ts = T.measure(cm, tg)
        if tg.family != "host":  # (the host figure is Berkeley's own, see elf_sizes)
            text, data, bss = berkeley(tg.size_tool, ts.firmware_elf)
            assert ts.firmware_flash == text + data
            assert ts.firmware_ram == data + bss
        assert ts.controller_flash > 0 and ts.stack_step > 0
        ab = 1 if adt == "int8" else 4
        lay = layout(cm)
        assert ts.state_bytes == lay.state_bytes(4, act_bytes=ab, packed=tg.family == "avr")
        if tg.family != "host":
            # the rule table is in flash: the controller adds nothing to RAM but its state
            # (mps2.ld aligns .bss to 4 bytes; AVR aligns nothing)
            align = 4 if tg.family == "cortex_m" else 1
            want = -(-ts.state_bytes // align) * align
            assert ts.controller_ram == want, (ts.controller_ram, ts.state_bytes)


@pytest.mark.toolchain
def test_avr_rule_table_is_progmem():
    tg = need("atmega328p")
    cm = to_cmodel(policy("nchl"), name="pm")
    ts = T.measure(cm, tg)
    syms = subprocess.run(
        ["avr-nm", ts.firmware_elf], capture_output=True, text=True, check=True
    ).stdout
    kinds = {ln.split()[-1]: ln.split()[-2] for ln in syms.splitlines() if len(ln.split()) == 3}
    for arr in ("pm_A", "pm_B", "pm_C", "pm_D"):
        assert kinds[arr].lower() == "t", (arr, kinds[arr])  # .text (flash), not .data
    assert "pgm_read_float" in read_runtime("wnchl_math.h")


@pytest.mark.toolchain
def test_does_not_fit_errors():
    tg = need("atmega328p")
    # WNcHL ant-high in float32: 5 kB of state on a 2 kB chip
    cm = to_cmodel(policy("wnchl", sizes=(28, 256, 128, 8)), name="big")
    ts = T.measure(cm, tg)
    assert not ts.fits
    with pytest.raises(T.TargetError, match=r"needs \d+ B RAM .*atmega328p has 2048 B"):
        T.check_fit(ts)
    # The error says what to try; the ATmega2560's 8 kB holds it.
    hints = T.fit_hints(cm, ts)
    assert hints[0] == "--activation-dtype int8" and hints[-1] == "--target atmega2560"
    with pytest.raises(T.TargetError, match=r"B over\); try --activation-dtype int8 or "):
        T.check_fit(ts, hints)
    # NcHL ant-high: the weights alone are 160 kB, avr-gcc cannot even declare them
    with pytest.raises(
        T.TargetError, match=r"needs 1\d{5} B RAM, atmega328p has 2048 B.*try --model wnchl"
    ):
        T.measure(to_cmodel(policy("nchl", sizes=(28, 256, 128, 8)), name="bign"), tg)
    # ... and in int8 the same WNcHL fits, stack included
    ts8 = T.measure(
        to_cmodel(policy("wnchl", sizes=(28, 256, 128, 8)), name="big8", activation_dtype="int8"),
        tg,
    )
    T.check_fit(ts8)
    assert ts8.ram_needed <= 2048 and ts8.firmware_flash <= 32768


RUNS = [
    ("cortex-m4", "wnchl", "float"),
    ("cortex-m4", "nchl", "int8"),
    ("cortex-m0plus", "hl", "float"),
    ("atmega328p", "wnchl", "int8"),
    ("atmega328p", "nchl", "float"),
    ("atmega2560", "wnchl", "int16"),
]


@pytest.mark.toolchain
@pytest.mark.parametrize("name,model,adt", RUNS)
def test_emulator_run_agrees_with_python(name, model, adt):
    tg = need(name)
    p = policy(model, seed=5)
    obs = obs_stream(6, 20, seed=6)
    chk = on_target.verify_on_target(
        p, tg, observations=obs, name=f"run_{model}", activation_dtype=adt
    )
    assert chk.passed, chk.to_text()
    assert chk.steps == 20
    assert chk.cost_median is not None and chk.cost_median > 100
    if tg.family == "avr":
        assert chk.cost_unit == "cycles"
        assert 0 < chk.stack_used <= chk.size.stack_estimate
    else:
        assert chk.cost_unit == "instructions"
        assert 0 < chk.stack_used + chk.size.stack_main <= chk.size.stack_estimate
    # The same C on another target: bit-equal in every format, float too (the kernel's
    # float32 tanh is its own; with each libm's tanhf AVR float was 25-35 % bit-equal).
    assert chk.bits_equal_host == 1.0


@pytest.mark.toolchain
def test_emulator_detects_a_wrong_export(monkeypatch):
    tg = need("atmega328p")
    p = policy("wnchl", seed=7)
    obs = obs_stream(6, 10)
    real = on_target.python_actions
    monkeypatch.setattr(
        on_target,
        "python_actions",
        lambda pol, o, dt, adt="float", *a: real(pol.with_model("wnchl", mw=3), o, dt, adt, *a),
    )
    chk = on_target.verify_on_target(
        p,
        tg,
        observations=obs,
        name="wrong",
        activation_dtype="int8",
        host_reference=False,
        with_size=False,
    )
    assert not chk.passed


@pytest.mark.toolchain
@pytest.mark.slow
def test_recorded_episode_and_cli(tmp_path, capsys):
    from wnchl.cli import main

    tg = need("atmega328p")
    p = wnchl.make_policy(
        "wnchl",
        (28, 12, 8),
        np.random.default_rng(2).uniform(-1, 1, (48, 5)),
        mw=2,
        task="ant-medium",
    )
    path = p.save(tmp_path / "p.policy")
    out = tmp_path / "exp"
    assert (
        main(
            [
                "export",
                str(path),
                "--out",
                str(out),
                "--name",
                "ctl",
                "--target",
                tg.name,
                "--activation-dtype",
                "int8",
                "--arduino",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "target atmega328p" in text and "fits" in text
    assert (out / "ctl.atmega328p.json").exists()
    assert (
        main(
            [
                "verify",
                str(path),
                "--target",
                tg.name,
                "--activation-dtype",
                "int8",
                "--max-steps",
                "15",
                "--name",
                "ctl",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "15 recorded steps" in text and "cycles" in text and "PASS" in text
    # too big for the chip: one-line error, exit code 2
    big = wnchl.make_policy("wnchl", (28, 256, 128, 8), np.zeros((420, 5)), mw=2)
    bpath = big.save(tmp_path / "big.policy")
    assert (
        main(
            [
                "export",
                str(bpath),
                "--out",
                str(tmp_path / "b"),
                "--target",
                "atmega328p",
                "--no-measure",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "atmega328p has 2048 B" in err[0]


def test_build_helper_accepts_cross_compiler(tmp_path):
    # cbridge.build with cc=...: an unknown compiler is a clear BuildError, not a crash
    with pytest.raises(BuildError):
        build(
            {"a.c": "int main(void){return 0;}\n"},
            ["a.c"],
            kind="exe",
            output="a",
            cc=str(tmp_path / "no-such-gcc"),
        )
