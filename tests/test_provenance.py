"""Runs with provenance (RUN/provenance.json) and the optional trackers (TensorBoard, W&B),
fed from the same per-generation records as log.jsonl."""

from __future__ import annotations

import json
import platform
import struct
import subprocess
import sys
from datetime import UTC, datetime
from importlib.metadata import version
from pathlib import Path

import pytest
from test_es_toytask import register_toy

import wnchl
from wnchl import provenance
from wnchl.cli import main
from wnchl.errors import ConfigError
from wnchl.heldout import read_scores
from wnchl.train import make_config, read_log, resume, train

register_toy()
ROOT = Path(__file__).resolve().parents[1]


def _cfg(out: Path, **kw):
    base = dict(task="toy-target", model="nchl", es="es1", pop=6, gens=3, out=str(out))
    return make_config({**base, "plugins": ["test_es_toytask"], **kw})


def test_a_run_records_where_it_came_from(tmp_path: Path) -> None:
    assert main(["params", "--json"]) == 0  # a command line ends with its command
    t0 = datetime.now(UTC).replace(microsecond=0)
    train(_cfg(tmp_path / "run", gens=2), progress="off")
    t1 = datetime.now(UTC)
    data = provenance.read(tmp_path / "run")
    (s,) = data["sessions"]
    assert s["kind"] == "start" and s["wnchl"] == wnchl.__version__ == version("wnchl")
    assert t0 <= datetime.fromisoformat(s["started"]) <= t1
    assert s["argv"] == sys.argv and s["host"] == platform.node()  # the API: the process's
    assert s["python"] == platform.python_version()
    for dist in ("numpy", "pybullet", "pymunk", "scipy"):
        assert s["packages"][dist] == version(dist), dist
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True)
    if head.returncode == 0:  # the tests run from a checkout: its commit is recorded
        assert s["git"]["commit"] == head.stdout.decode().strip()
        assert isinstance(s["git"]["dirty"], bool)
    # a resume adds its own session; the first one is kept as it was
    assert (
        main(["train", "--resume", str(tmp_path / "run"), "--gens", "3", "--progress", "off"]) == 0
    )
    sessions = provenance.read(tmp_path / "run")["sessions"]
    assert [x["kind"] for x in sessions] == ["start", "resume"] and sessions[0] == s
    assert sessions[1]["argv"][:3] == ["wnchl", "train", "--resume"]  # the CLI: its command


def test_the_arithmetic_record_names_the_kernels_and_a_changed_one_is_noted_on_resume(
    tmp_path: Path, capsys
) -> None:
    here = provenance.arithmetic()
    assert here["cpu"] and all(isinstance(x, str) for x in here["blas"] + here["numpy_simd"])
    assert provenance.arithmetic_change(here, here) is None
    assert provenance.arithmetic_change(None, here) is None  # a run recorded before this
    other = dict(here, cpu="Another CPU", blas=["openblas 0.3.31 SkylakeX"])
    note = provenance.arithmetic_change(other, here)
    assert note is not None and "\n" not in note
    assert "Another CPU" in note and "SkylakeX" in note and "BLAS kernels" in note
    assert "numpy" not in note  # only what differs is named
    note = provenance.arithmetic_change(dict(here, numpy_simd=["X86_V3", "X86_V4"]), here)
    assert note is not None and "X86_V4" in note and "BLAS" not in note
    # A run begun with the gemm NcHL update (a record without the key) rounds otherwise
    # now; the update is NcHL's alone, so other models' runs are not told.
    old = {k: v for k, v in here.items() if k != "nchl_update"}
    note = provenance.arithmetic_change(old, here, "nchl")
    assert note is not None and "the NcHL update rank-8 gemm -> synapse loop" in note
    assert provenance.arithmetic_change(old, here, "wnchl") is None
    assert provenance.arithmetic_change(here, here, "nchl") is None
    assert provenance.arithmetic_change(old, here, "nchl", fixed=True) is None  # integers
    # The same for WNcHL's products, where a training controller's rounding changed:
    # "2-row" -> "rows": compact caches (11..323 slots on ant-high then) from 32 slots,
    # window sums (bigger windows) from 8; "rows" -> "fixed order": every window the
    # compact caches take now (11..2605), no window sums; "fixed order" -> "fixed window":
    # the window sums (past 2605 on ant-high), not the compact caches; slot caches
    # (M_w <= 10) never.
    ant = (28, 256, 128, 8)
    for then, cases in (
        ("2-row", ((2, False), (10, False), (11, True), (32, True), (400, True), (3000, True))),
        ("rows", ((2, False), (10, False), (11, True), (31, True), (400, True), (3000, True))),
        ("fixed order", ((2, False), (10, False), (11, False), (2605, False), (3000, True))),
    ):
        old = {**here, "wnchl_products": then}
        if then == "2-row":
            del old["wnchl_products"]  # records before the key: the 2-row products
        for mw, told in cases:
            note = provenance.arithmetic_change(old, here, "wnchl", mw=mw, sizes=ant)
            assert (note is not None) == told, (then, mw)
            if told:
                assert note is not None and f"the WNcHL products {then} -> fixed window" in note
    # Between the two old versions, as the rule of the day said: compact caches from 32.
    old_rows = {**here, "wnchl_products": "rows"}
    older = {k: v for k, v in here.items() if k != "wnchl_products"}
    for mw, told in ((31, False), (32, True), (400, True), (7, False)):
        note = provenance.arithmetic_change(older, old_rows, "wnchl", mw=mw, sizes=ant)
        assert (note is not None) == told, mw
    assert provenance.arithmetic_change(old, here, "wnchl", mw=400, sizes=ant, fixed=True) is None
    assert provenance.arithmetic_change(old, here, "nchl") is None

    run = tmp_path / "run"
    train(_cfg(run, gens=2), progress="off")
    (first,) = provenance.read(run)["sessions"]
    assert first["arithmetic"] == here  # recorded with the session
    capsys.readouterr()
    resume(run, overrides={"gens": 3}, progress="off")
    assert "note: this run started on" not in capsys.readouterr().err  # same machine
    data = provenance.read(run)
    data["sessions"][0]["arithmetic"] = other  # as if it had started on an AVX-512 host
    (run / "provenance.json").write_text(json.dumps(data))
    resume(run, overrides={"gens": 4}, progress="off")
    err = capsys.readouterr().err
    assert "note: this run started on Another CPU" in err and "SkylakeX" in err


@pytest.mark.skipif(platform.machine() != "x86_64", reason="OpenBLAS x86 core names")
def test_the_arithmetic_record_sees_a_pinned_openblas_kernel(tmp_path: Path) -> None:
    # The record is read off the loaded libraries, so pinning a kernel (as
    # docs/reproducibility.md tells) shows in it, and the pinned kernel rounds differently.
    code = (
        "import json, numpy as np; from wnchl import provenance; "
        "r = np.random.default_rng(0); a = r.normal(size=(256, 97)); x = r.normal(size=256); "
        "print(json.dumps([provenance.arithmetic()['blas'], (x @ a).tobytes().hex()]))"
    )

    def run(core: str) -> list:
        env = {**__import__("os").environ, "OPENBLAS_CORETYPE": core}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True)
        assert out.returncode == 0, out.stderr.decode()
        return json.loads(out.stdout)

    (blas_a, bits_a), (blas_b, bits_b) = run("Nehalem"), run("SandyBridge")
    if not any("openblas" in b for b in blas_a):
        pytest.skip("numpy is not linked to OpenBLAS here")
    assert all("Nehalem" in b for b in blas_a if b.startswith("openblas"))
    assert blas_a != blas_b
    if "avx" in Path("/proc/cpuinfo").read_text():  # else OpenBLAS falls back to Nehalem
        assert bits_a != bits_b  # why the record matters: the same product, other bits


def test_no_commit_outside_a_checkout_and_a_damaged_file_never_stops_a_run(tmp_path: Path) -> None:
    pkg = tmp_path / "site-packages" / "wnchl"
    pkg.mkdir(parents=True)
    assert provenance.git_commit(pkg) is None  # not in a repository
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    assert provenance.git_commit(pkg) is None  # in someone else's repository, not its own
    run = tmp_path / "run"
    train(_cfg(run, gens=1), progress="off")
    (run / "provenance.json").write_text("{not json")
    resume(run, overrides={"gens": 2}, progress="off")
    data = provenance.read(run)
    assert [x["kind"] for x in data["sessions"]] == ["resume"] and "replaced" in data["note"]


def test_provenance_is_a_run_file_no_output_flag_overwrites(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    train(_cfg(run, gens=1), progress="off")
    assert main(["eval", str(run), "--episodes", "1", "--json", str(run / "provenance.json")]) == 2
    assert "the run's provenance.json" in capsys.readouterr().err


# ------------------------------------------------------------------------ trackers


def _tf_records(path: Path) -> list[bytes]:
    """The payloads of a TFRecord file: length (u64), crc, payload, crc."""
    data, out, pos = path.read_bytes(), [], 0
    while pos < len(data):
        (n,) = struct.unpack("<Q", data[pos : pos + 8])
        out.append(data[pos + 12 : pos + 12 + n])
        pos += 12 + n + 4
    return out


def test_tensorboard_scalars_are_the_log_records(tmp_path: Path) -> None:
    try:
        from tensorboardX.proto.event_pb2 import Event
    except ImportError:
        pytest.skip("the TensorBoard extra is not installed: pip install 'wnchl[tensorboard]'")
    run = tmp_path / "run"
    args = ["train", "--task", "toy-target", "--plugin", "test_es_toytask", "--pop", "6"]
    assert (
        main([*args, "--gens", "3", "--out", str(run), "--tensorboard", "--progress", "off"]) == 0
    )
    files = sorted((run / "tensorboard").glob("events.out.tfevents.*"))
    assert len(files) == 1
    seen: dict[tuple[str, int], float] = {}
    for rec in _tf_records(files[0]):
        ev = Event.FromString(rec)
        for v in ev.summary.value:
            if v.HasField("simple_value"):
                seen[(v.tag, ev.step)] = v.simple_value
    log = read_log(run)
    assert len(log) == 3
    for r in log:
        for key, tag in (("best", "fitness/best"), ("best_so_far", "fitness/best_so_far")):
            assert seen[(tag, r["gen"])] == pytest.approx(r[key], rel=1e-6)  # float32 in TB
        assert seen[("budget/evaluations", r["gen"])] == r["evaluations"]
    assert json.loads((run / "config.json").read_text())["tensorboard"] is True
    # The held-out tests of --test-every are scalars too, at their solution's generation.
    tested = tmp_path / "tested"
    args += ["--max-evals", "18", "--test-every", "6", "--test-episodes", "2"]
    assert main([*args, "--out", str(tested), "--tensorboard", "--progress", "off"]) == 0
    seen = {}
    for f in (tested / "tensorboard").glob("events.out.tfevents.*"):
        for rec in _tf_records(f):
            ev = Event.FromString(rec)
            for v in ev.summary.value:
                if v.HasField("simple_value"):
                    seen[(v.tag, ev.step)] = v.simple_value
    scores = read_scores(tested)
    assert sorted(scores) == [6, 12, 18]
    for r in scores.values():
        assert seen[("test/mean", r["generation"])] == pytest.approx(r["mean"], rel=1e-6)
        assert seen[("test/std", r["generation"])] == pytest.approx(r["std"], rel=1e-6)


def test_wandb_offline_logs_the_same_records(tmp_path: Path, monkeypatch) -> None:
    pytest.importorskip(
        "wandb", reason="the W&B extra is not installed: pip install 'wnchl[wandb]'"
    )
    monkeypatch.setenv("WANDB_MODE", "offline")  # nothing leaves the machine
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.setenv("WANDB_ERROR_REPORTING", "false")
    run = tmp_path / "run"
    train(_cfg(run, wandb=True), progress="off")
    import wandb

    wandb.teardown()  # finish() may return before wandb-core's writer has flushed the file
    (offline,) = list((run / "wandb").glob("offline-run-*"))
    (records,) = list(offline.glob("run-*.wandb"))  # the run's records, as W&B would sync them
    data = records.read_bytes()
    assert b"fitness/best_so_far" in data and b"budget/evaluations" in data
    for r in read_log(run):  # every logged value, as W&B serialises it (JSON)
        assert json.dumps(r["best"]).encode() in data
        assert json.dumps(r["mean"]).encode() in data


def test_wandb_that_cannot_start_is_one_line_and_the_run_resumes_without_it(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    wandb = pytest.importorskip(
        "wandb", reason="the W&B extra is not installed: pip install 'wnchl[wandb]'"
    )

    def no_login(**kwargs: object) -> None:  # what wandb.init raises without an API key
        raise wandb.errors.UsageError("No API key configured. Use `wandb login` to log in.")

    monkeypatch.setattr(wandb, "init", no_login)
    run = tmp_path / "run"
    args = ["train", "--task", "toy-target", "--plugin", "test_es_toytask", "--pop", "6"]
    args += ["--gens", "3", "--progress", "off"]
    assert main([*args, "--out", str(run), "--wandb"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No API key configured" in err, err
    assert f"wnchl train --resume {run}" in err
    # The run kept its first checkpoint; --no-wandb resumes it, with the same results.
    assert main(["train", "--resume", str(run), "--no-wandb", "--progress", "off"]) == 0
    assert json.loads((run / "config.json").read_text())["wandb"] is False
    assert main([*args, "--out", str(tmp_path / "plain")]) == 0
    strip = ("wall_time", "gen_time")
    assert [{k: v for k, v in r.items() if k not in strip} for r in read_log(run)] == [
        {k: v for k, v in r.items() if k not in strip} for r in read_log(tmp_path / "plain")
    ]


def test_a_missing_tracker_package_is_a_one_line_error_before_training(
    tmp_path: Path, monkeypatch
) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "tensorboardX" else real(name, *a),
    )
    with pytest.raises(ConfigError, match=r"--tensorboard needs tensorboardX: pip install"):
        train(_cfg(tmp_path / "run", tensorboard=True), progress="off")
    assert not (tmp_path / "run").exists()  # refused before the run directory was made


def test_a_wnchl_run_recorded_with_w0_uniform_resumes_as_zeros(tmp_path: Path, capsys) -> None:
    """Runs from before wnchl refused w0 = "uniform" (ignored then) continue, with a note."""
    from wnchl.checkpoint import read_checkpoint, write_checkpoint

    run = tmp_path / "run"
    train(_cfg(run, model="wnchl", mw=2, gens=2), progress="off")
    ck = read_checkpoint(run)
    write_checkpoint(run, config={**ck.config, "w0": "uniform"}, state=ck.state, book=ck.book)
    capsys.readouterr()
    resume(run, overrides={"gens": 3}, progress="off")
    assert "note: w0 = 'uniform' ignored (wnchl has no weights)" in capsys.readouterr().err
    assert read_checkpoint(run).config["w0"] == "zeros"
    assert [r["gen"] for r in read_log(run)] == [0, 1, 2]  # continued, not restarted
