"""Checkpoints: every strategy state round-trips bit for bit through npz + JSON, stays
small, and nothing read from disk can run code or make us allocate without bound."""

from __future__ import annotations

import dataclasses
import io
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wnchl.checkpoint import (
    CHECKPOINT,
    CheckpointError,
    decode,
    encode,
    read_checkpoint,
    write_checkpoint,
)
from wnchl.es import STRATEGIES, make_strategy

# The strategies of the learning study (full CMA-ES is not one: its covariance alone is
# 1104² float64 = 9.7 MB, and at that size it learns too slowly to matter).
STUDY = [s for s in STRATEGIES if s not in ("cmaes", "random")]
BOOK0 = {
    "best_genome": None,
    "best_fitness": -np.inf,
    "best_generation": -1,
    "evaluations": 0,
    "env_steps": 0,
    "wall_time": 0.0,
}


def _evolved(name: str, dim: int, gens: int = 3, **kw):
    es = make_strategy(name, dim=dim, **kw)
    s = es.init(7, dim)
    for _ in range(gens):
        pop, s = es.ask(s)
        s, _ = es.tell(s, pop, -np.sum(np.sin(3 * pop) * pop, axis=1))
    return es, s


def _assert_same(a, b) -> None:
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
            assert x.tobytes() == y.tobytes(), f.name  # bit for bit (signed zeros too)
        else:
            assert type(x) is type(y) and (x == y or (x != x and y != y)), f.name


@pytest.mark.parametrize("name", STRATEGIES)
@pytest.mark.parametrize("gens", [0, 4])
def test_every_state_round_trips_bit_for_bit(name: str, gens: int, tmp_path: Path) -> None:
    es, s = _evolved(name, 9, gens)
    book = dict(BOOK0)
    if gens:
        book.update(
            best_genome=np.random.default_rng(0).normal(size=9) / 3,
            best_fitness=0.1 + 0.2,
            best_generation=2,
            evaluations=40,
            env_steps=1234,
            wall_time=1 / 3,
        )
    cfg = {"task": "x", "es": name, "sigma": None, "task_kwargs": {"a": 1}}
    write_checkpoint(tmp_path, config=cfg, state=s, book=book)
    ck = read_checkpoint(tmp_path)
    _assert_same(ck.state, s)
    assert ck.config == cfg
    for k, v in book.items():
        got = ck.book[k]
        assert (
            np.array_equal(got, v)
            if isinstance(v, np.ndarray)
            else got == v and type(got) is type(v)
        )
    # The restored state continues exactly as the original.
    for _ in range(2):
        pa, s = es.ask(s)
        pb, t = es.ask(ck.state)
        assert np.array_equal(pa, pb)
        f = -np.sum(pa**2, axis=1)
        s, _ = es.tell(s, pa, f)
        ck = dataclasses.replace(ck, state=es.tell(t, pb, f)[0])
        _assert_same(ck.state, s)


@pytest.mark.parametrize("name", STUDY)
def test_study_checkpoints_on_ant_medium_nchl_stay_under_1_mb(name: str) -> None:
    _, s = _evolved(name, 1104, gens=1, popsize=24 if name != "sep-cmaes" else None)
    book = dict(BOOK0, best_genome=np.ones(1104), best_fitness=1.0, best_generation=0)
    size = len(encode({"task": "ant-medium"}, s, book))
    assert size < 1_000_000, (name, size)


def test_an_old_pickle_checkpoint_is_refused_in_one_line(tmp_path: Path) -> None:
    class Boom:
        def __reduce__(self):
            return (Path.touch, (tmp_path / "pwned",))

    (tmp_path / "checkpoint.pkl").write_bytes(pickle.dumps({"state": Boom()}))
    with pytest.raises(CheckpointError, match="pickle checkpoint of an older wnchl") as exc:
        read_checkpoint(tmp_path)
    assert "\n" not in str(exc.value) and not (tmp_path / "pwned").exists()
    # The same pickle under the new name is not an npz archive: refused, never unpickled.
    (tmp_path / CHECKPOINT).write_bytes((tmp_path / "checkpoint.pkl").read_bytes())
    with pytest.raises(CheckpointError, match="not an npz archive"):
        read_checkpoint(tmp_path)
    assert not (tmp_path / "pwned").exists()


def _good() -> bytes:
    _, s = _evolved("es2", 5, 2, popsize=4)
    return encode({"task": "x"}, s, dict(BOOK0))


def _members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _zip(members: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    return buf.getvalue()


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, a, allow_pickle=True)
    return buf.getvalue()


def _with_meta(data: bytes, edit) -> bytes:
    m = _members(data)
    meta = json.loads(np.load(io.BytesIO(m["meta.npy"])).tobytes())
    edit(meta)
    m["meta.npy"] = _npy(np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    return _zip(m)


@pytest.mark.parametrize(
    "forge,message",
    [
        (lambda d: d[: len(d) // 2], "damaged checkpoint"),
        (
            lambda d: _zip({**_members(d), "state.theta.npy": _npy(np.array([{}], dtype=object))}),
            "wrong size|damaged",
        ),
        (
            lambda d: _zip({**_members(d), "state.theta.npy": _npy(np.zeros(5, np.float32))}),
            "expected float64",
        ),
        (lambda d: _zip({**_members(d), "state.theta.npy": _npy(np.zeros(6))}), "float64 \\(5,\\)"),
        (lambda d: _zip({**_members(d), "extra.npy": _npy(np.zeros(1))}), "unexpected members"),
        (lambda d: _with_meta(d, lambda m: m.update(version=3)), "too new"),
        (lambda d: _with_meta(d, lambda m: m.update(format="other")), "not a wnchl checkpoint"),
        (lambda d: _with_meta(d, lambda m: m.update(state_class="os.system")), "unknown strategy"),
        (lambda d: _with_meta(d, lambda m: m["state"].pop("lr")), "'lr' is missing"),
        (lambda d: _with_meta(d, lambda m: m["state"].update(lr="0.1")), "must be a number"),
        (lambda d: _with_meta(d, lambda m: m["state"].update(generation=True)), "integer"),
        (lambda d: _with_meta(d, lambda m: m["state"].update(dim=10**12)), "expected float64"),
        (lambda d: _with_meta(d, lambda m: m["book"].update(evaluations=-1)), ">= 0"),
        (lambda d: _with_meta(d, lambda m: m["state"].update(sneaky=1)), "unknown state fields"),
        (lambda d: _with_meta(d, lambda m: m["state"].update(generation=-5)), "'generation'.*>= 0"),
        (lambda d: _with_meta(d, lambda m: m["state"].update(sigma=-0.1)), "'sigma'.*positive"),
    ],
)
def test_forged_checkpoints_fail_with_one_line_errors(forge, message: str) -> None:
    with pytest.raises(CheckpointError, match=message) as exc:
        decode(forge(_good()))
    assert "\n" not in str(exc.value)


def test_a_forged_header_cannot_make_us_allocate(tmp_path: Path) -> None:
    # A member whose npy header claims 10^12 float64 values but holds a few bytes.
    m = _members(_good())
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
    )
    m["state.theta.npy"] = header.getvalue() + b"\0" * 40
    with pytest.raises(CheckpointError, match="expected float64|damaged"):
        decode(_zip(m))
