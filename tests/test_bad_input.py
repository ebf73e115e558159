"""Bad policy files and bad API arguments: one error of the package's own type, naming
the file or the argument; never a plain ValueError / TypeError / MemoryError."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_es_toytask import register_toy

import wnchl
from wnchl.errors import ArgumentError, ConfigError, PolicyFileError, WnchlError
from wnchl.es import make_strategy
from wnchl.export import ExportError, check_name, export_policy
from wnchl.policy import FORMAT

register_toy()
SIZES = (3, 4, 2)


def _good() -> wnchl.Policy:
    rules = np.random.default_rng(0).uniform(-1, 1, (9, 5))
    return wnchl.make_policy("nchl", SIZES, rules, task="toy-target")


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, arr, allow_pickle=True)
    return buf.getvalue()


def _write(path: Path, *, meta: dict | None = None, rules: bytes | None = None, **drop) -> Path:
    """A policy file with ``meta`` overriding the good policy's fields, raw ``rules`` bytes."""
    m = {"format": FORMAT, "version": 1, **_good().describe(), "meta": {}}
    m.update(meta or {})
    members = {
        "meta.npy": _npy(np.frombuffer(json.dumps(m).encode(), dtype=np.uint8)),
        "rules.npy": rules if rules is not None else _npy(_good().rules),
    }
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _huge_header() -> bytes:
    return _npy(np.zeros((2, 5))).replace(b"(2, 5)", b"(1000000000000, 5)")


@pytest.mark.parametrize(
    "make,message",
    [
        (
            lambda p: (np.save(p.with_suffix(".npy"), np.zeros(3)), p.with_suffix(".npy"))[1],
            "bare .npy",
        ),
        (lambda p: _write(p, rules=_huge_header()), r"claims shape \(1000000000000, 5\)"),
        (lambda p: _write(p, meta={"model": "wnchl", "mw": 10**9}), r"mw must be in \[1, 10000\]"),
        (lambda p: _write(p, meta={"task": 5}), "task must be str/null, got 5"),
        (lambda p: _write(p, meta={"w0": "uniform", "seed": -1}), "seed must be >= 0, got -1"),
        (lambda p: _write(p, meta={"sizes": [3.0, 4.9, 2]}), "sizes must be integers"),
        (lambda p: _write(p, meta={"version": True}), "version True"),
        (lambda p: _write(p, meta={"model": "wnchl", "mw": True}), "mw must be int/null, got True"),
        (lambda p: _write(p, meta={"eta": float("nan")}), "eta must be finite"),
        (lambda p: _write(p, rules=_npy(_good().rules + 1j)), "rules must be real numbers"),
        (lambda p: _write(p, rules=_npy(np.array([[object()] * 5] * 9))), "Python objects"),
        (lambda p: _write(p, rules=_npy(_good().rules)[:-8]), "truncated or corrupt"),
        (lambda p: _write(p, meta={"sizes": "345"}), "sizes must be list"),
        (lambda p: _write(p, meta={"meta": [1]}), "meta must be dict/null"),
    ],
    ids=[
        "bare-npy",
        "header-1e12",
        "mw-1e9",
        "task-5",
        "seed-minus-1",
        "sizes-float",
        "version-true",
        "mw-true",
        "eta-nan",
        "complex-rules",
        "object-rules",
        "short-rules",
        "sizes-string",
        "meta-list",
    ],
)
def test_broken_policy_files_give_one_policy_file_error(tmp_path: Path, make, message) -> None:
    path = make(tmp_path / "bad.policy")
    with pytest.raises(PolicyFileError, match=message) as info:
        wnchl.load_policy(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_good_file_written_by_hand_still_loads(tmp_path: Path) -> None:
    # The hand-made writer above is the reference for the cases it breaks.
    pol = wnchl.load_policy(_write(tmp_path / "ok.policy"))
    np.testing.assert_array_equal(pol.rules, _good().rules)


def test_cli_refuses_a_bare_npy_in_one_line(tmp_path: Path, capsys) -> None:
    from wnchl.cli import main

    np.save(tmp_path / "x.npy", np.zeros(3))
    (tmp_path / "x.npy").rename(tmp_path / "x.policy")
    assert main(["export", str(tmp_path / "x.policy"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bare .npy" in err


_Z = np.zeros((9, 5))
# (call, the message it must give); every one used to raise a plain ValueError, TypeError,
# AttributeError, OverflowError or MemoryError (or be accepted).
PROBES = [
    (lambda: wnchl.make_policy("nchl", "463", np.zeros((13, 5))), "sequence of integers"),
    (lambda: wnchl.make_policy("nchl", (3.5, 4, 2), _Z), "layer sizes must be integers"),
    (lambda: wnchl.make_policy("nchl", (10**6, 10**6), np.zeros((2 * 10**6, 5))), "synapses"),
    (lambda: wnchl.make_policy("nchl", SIZES, "abc"), "rules must be real numbers"),
    (lambda: wnchl.make_policy("nchl", SIZES, [[1, 2], [3]]), "rules must be a rectangular"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z + 1j), "rules must be real numbers"),
    (lambda: wnchl.make_policy("wnchl", SIZES, _Z, mw=True), "mw must be an integer"),
    (lambda: wnchl.make_policy("wnchl", SIZES, _Z, mw=float("nan")), "mw must be an integer"),
    (lambda: wnchl.make_policy("wnchl", SIZES, _Z, mw=10**9), r"mw must be in \[1, 10000\]"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z, eta="x"), "eta must be a real number"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z, seed="x"), "seed must be an integer"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z, w0="uniform", seed=-1), "seed must be >= 0"),
    (lambda: wnchl.make_policy("wnchl", SIZES, _Z, mw=2, w0="uniform"), "has no weights"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z, task=5), "task must be a task name"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z, meta="ab"), "meta must be a dict"),
    (lambda: wnchl.make_policy("nchl", SIZES, _Z, meta={"a": {1}}), "JSON-serialisable"),
    (lambda: wnchl.load_policy(None), "path must be a file name"),
    (lambda: wnchl.policy_from_genome("x", model="nchl", sizes=SIZES), "genome must be real"),
    (lambda: wnchl.policy_from_genome(np.zeros((2, 20)), model="nchl", sizes=SIZES), "1-D"),
    (lambda: wnchl.table1(mw="x"), "mw must be an integer"),
    (lambda: wnchl.batch_controller([1, 2]), "policies must be a list of Policy"),
    (lambda: wnchl.batch_controller(_good()), "policies must be a list of Policy"),
    (lambda: _good().controller("x"), "dtype must be float32 or float64"),
    (lambda: _good().with_model("wnchl", mw="a"), "mw must be an integer"),
    (lambda: wnchl.make_task(None), "task name must be a str"),
    (lambda: wnchl.make_task("ant-medium", max_steps="x"), "ant-medium: max_steps must be an int"),
    (lambda: wnchl.register_task(5, None), "name must be a non-empty str"),
    (lambda: make_strategy("es1", popsize="x"), "pop must be an integer"),
    (lambda: make_strategy("es1", popsize=10**12), "pop must be <= 100000"),
    (lambda: make_strategy("es1", sigma="x"), "sigma must be a real number"),
    (lambda: make_strategy("cmaes", init_range=float("nan")), "init_range must be finite"),
    (lambda: wnchl.rollout(_good(), "toy-target", seed=-1), "seed must be >= 0"),
    (lambda: wnchl.rollout(_good(), "toy-target", max_steps="x"), "max_steps must be an integer"),
    (lambda: wnchl.rollout(None, "toy-target"), "expected a policy or a controller"),
    (lambda: wnchl.rollout(_good(), None), "task must be a Task or a task name"),
    (lambda: export_policy(_good(), None, measure=False), "out_dir must be a file name"),
    (lambda: export_policy(_good(), "x", model="wnchl", mw=10**9, measure=False), "mw must be"),
    (lambda: _good().save(None), "path must be a file name"),
    (lambda: _good().controller().step("abc"), r"observation must be \(3,\) real numbers"),
    (lambda: _good().controller().step([[1, 2], [3]]), "observation must be"),
    (lambda: make_strategy("es1", dim="x"), "dim .* must be an integer"),
    (lambda: make_strategy("pgpe", dim=0), "dim .* must be >= 1"),
    (lambda: wnchl.make_task("ant-medium", max_steps=-1), "ant-medium: max_steps must be >= 1"),
    (lambda: wnchl.make_task("vsr-worm-high", episode_steps="x"), "episode_steps must be an"),
]


@pytest.mark.parametrize("call,message", PROBES, ids=[f"probe{i}" for i in range(len(PROBES))])
def test_api_probes_raise_the_package_error_naming_the_argument(call, message) -> None:
    with pytest.raises(WnchlError, match=message) as info:
        call()
    if isinstance(info.value, ArgumentError):  # old `except ValueError/TypeError` still works
        assert isinstance(info.value, ValueError) and isinstance(info.value, TypeError)
    assert isinstance(info.value, ArgumentError | ConfigError | WnchlError)


@pytest.mark.parametrize("name", ["wnchl_target", "size_main", "startup", "firmware"])
def test_export_names_that_collide_with_runtime_files_are_refused(name: str) -> None:
    with pytest.raises(ExportError, match="runtime file|belongs to the C runtime"):
        check_name(name)
    assert check_name("my_" + name) == "my_" + name


@pytest.mark.parametrize("name", ["wnchl", "WNCHL", "wnchl_kernel_float", "Wnchl_kernel_fixed"])
def test_export_names_in_the_runtimes_namespace_are_refused(name: str) -> None:
    # `--name wnchl` wrote C that redefined the kernel's WNCHL_N_IN (and did not compile);
    # `--name wnchl_kernel_float` replaced the kernel's own header.
    with pytest.raises(ExportError, match="belongs to the C runtime"):
        check_name(name)
    assert check_name("wnchlx") == "wnchlx"
    assert check_name("wnchl_vsr_worm_low") == "wnchl_vsr_worm_low"  # its macros are its own


def test_a_wnchl_file_written_with_w0_uniform_still_loads(tmp_path: Path) -> None:
    """Files from before wnchl refused w0 = "uniform" (which it ignored) load as zeros."""
    path = _write(tmp_path / "old.policy", meta={"model": "wnchl", "mw": 2, "w0": "uniform"})
    p = wnchl.load_policy(path)
    assert (p.model, p.mw, p.w0) == ("wnchl", 2, "zeros")
    assert np.array_equal(p.rules, _good().rules)
    with pytest.raises(WnchlError, match="has no weights"):  # but no new one is made
        wnchl.make_policy("wnchl", SIZES, p.rules, mw=2, w0="uniform")
