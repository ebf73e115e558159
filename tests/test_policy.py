"""Genome <-> table mapping, policy files, conversion, parameter counts."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import wnchl
from wnchl.nets import PAPER_TABLE1, Net, genome_to_table, table1, table_to_genome
from wnchl.policy import FORMAT


@pytest.mark.parametrize("model", ["hl", "nchl", "wnchl"])
@pytest.mark.parametrize("eta", [None, 0.1])
def test_genome_table_round_trip(model: str, eta: float | None) -> None:
    rng = np.random.default_rng(0)
    sizes = (4, 6, 3)
    n = wnchl.genome_size(model, sizes, eta is not None)
    genome = rng.normal(size=n)
    table = genome_to_table(model, sizes, genome, eta)
    np.testing.assert_array_equal(table_to_genome(model, sizes, table, eta is not None), genome)
    policy = wnchl.policy_from_genome(
        genome, model=model, sizes=sizes, eta=eta, mw=2 if model == "wnchl" else None
    )
    np.testing.assert_array_equal(policy.genome(), genome)


def test_genome_skips_exactly_the_unused_entries() -> None:
    sizes = (2, 3, 2)
    net = Net(sizes)
    genome = np.arange(1, wnchl.genome_size("nchl", sizes, False) + 1, dtype=float)
    table = genome_to_table("nchl", sizes, genome, None)
    assert np.all(table[:2, 2] == 0)  # inputs: no B
    assert np.all(table[5:, 1] == 0)  # outputs: no A
    assert np.count_nonzero(table) == genome.size == 5 * net.n_neurons - 2 - 2
    # Row-major order: the first input neuron's η, A, C, D come first.
    np.testing.assert_array_equal(table[0], [1, 2, 0, 3, 4])
    fixed = genome_to_table("nchl", sizes, np.arange(1, 25, dtype=float), 0.1)
    np.testing.assert_array_equal(fixed[0], [0.1, 1, 0, 2, 3])
    np.testing.assert_array_equal(fixed[-1], [0.1, 0, 22, 23, 24])


def test_genome_of_wrong_length_is_refused() -> None:
    with pytest.raises(wnchl.WnchlError, match="genome has 3 values"):
        wnchl.policy_from_genome(np.zeros(3), model="nchl", sizes=(2, 2))


def test_table1_matches_the_paper() -> None:
    rows = {r.name: r for r in table1()}
    assert set(rows) == set(PAPER_TABLE1)
    for name, (hl, nchl) in PAPER_TABLE1.items():
        assert rows[name].hl == hl, name
        assert rows[name].nchl_paper == nchl, name
    assert rows["ant-medium"].nchl_nominal == 1140
    assert rows["ant-high"].nchl_nominal == 2100
    assert rows["ant-high"].nchl_effective == 2064
    assert rows["vsr-worm-low"].nchl_effective == 42
    # Genome length equals the effective count, for every row.
    for r in rows.values():
        assert wnchl.genome_size("nchl", r.sizes, r.fixed_eta) == r.nchl_effective
        assert wnchl.genome_size("hl", r.sizes, r.fixed_eta) == r.hl
    # Memory at M_w = 2 (values): Ant high NcHL W + 5N, WNcHL 5N + 2N.
    ah = rows["ant-high"]
    assert ah.mem_nchl_values == 40960 + 2100
    assert ah.mem_wnchl_values == 2100 + 2 * 420


def test_params_cli_text_and_json() -> None:
    text = subprocess.run(
        [sys.executable, "-m", "wnchl.cli", "params"], capture_output=True, text=True, check=True
    ).stdout
    assert "204800" in text and "97.52" in text and "2.60" in text
    out = subprocess.run(
        [sys.executable, "-m", "wnchl.cli", "params", "--json"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = json.loads(out)
    assert len(rows) == 8
    assert {r["name"]: r["hl"] for r in rows}["ant-medium"] == 61440
    bad = subprocess.run(
        [sys.executable, "-m", "wnchl.cli", "params", "--sizes", "a-b"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "--sizes must look like" in bad.stderr


def _policy(model: str = "wnchl") -> wnchl.Policy:
    rng = np.random.default_rng(1)
    sizes = (3, 4, 2)
    shape = Net(sizes).table_shape(model)
    return wnchl.make_policy(
        model,
        sizes,
        rng.uniform(-1, 1, shape),
        mw=2 if model == "wnchl" else None,
        eta=0.1,
        input_activation="identity",
        task="vsr-worm-low",
        meta={"fitness": 1.5},
    )


@pytest.mark.parametrize("model", ["hl", "nchl", "wnchl"])
def test_save_load_round_trip(tmp_path, model: str) -> None:
    p = _policy(model)
    path = p.save(tmp_path / "x.policy")
    q = wnchl.load_policy(path)
    assert q.describe() == p.describe()
    assert q.meta == {"fitness": 1.5}
    np.testing.assert_array_equal(q.rules, p.rules)
    assert not list(tmp_path.glob(".*tmp"))  # no temp file left behind
    obs = np.random.default_rng(2).normal(size=(10, 3))
    a, b = p.controller(), q.controller()
    a.reset()
    b.reset()
    for o in obs:
        np.testing.assert_array_equal(a.step(o), b.step(o))


def test_bad_files_are_rejected_with_a_one_line_message(tmp_path) -> None:
    good = _policy().save(tmp_path / "good.policy")
    data = good.read_bytes()

    truncated = tmp_path / "trunc.policy"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(wnchl.PolicyFileError, match=r"trunc\.policy: truncated or corrupt"):
        wnchl.load_policy(truncated)

    foreign = tmp_path / "foreign.policy"
    foreign.write_text("hello, I am a text file\n")
    with pytest.raises(wnchl.PolicyFileError, match=r"foreign\.policy: not a wnchl policy file"):
        wnchl.load_policy(foreign)

    other_npz = tmp_path / "other.npz"
    np.savez(other_npz, x=np.zeros(3))
    with pytest.raises(wnchl.PolicyFileError, match="not a wnchl policy file"):
        wnchl.load_policy(other_npz)

    newer = tmp_path / "newer.policy"
    meta = {"format": FORMAT, "version": 99, **_policy().describe()}
    with open(newer, "wb") as fh:
        np.savez(
            fh, rules=_policy().rules, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        )
    with pytest.raises(wnchl.PolicyFileError, match="version 99 is newer"):
        wnchl.load_policy(newer)

    with pytest.raises(wnchl.PolicyFileError, match="no such policy file"):
        wnchl.load_policy(tmp_path / "missing.policy")
    assert zipfile.is_zipfile(good)


def test_make_policy_validates_its_arguments() -> None:
    with pytest.raises(wnchl.WnchlError, match="unknown model"):
        wnchl.make_policy("mlp", (2, 2), np.zeros((4, 5)))
    with pytest.raises(wnchl.WnchlError, match=r"must have shape \(4, 5\)"):
        wnchl.make_policy("nchl", (2, 2), np.zeros((3, 5)))
    with pytest.raises(wnchl.WnchlError, match="needs mw"):
        wnchl.make_policy("wnchl", (2, 2), np.zeros((4, 5)))
    with pytest.raises(wnchl.WnchlError, match="w0 must be"):
        wnchl.make_policy("nchl", (2, 2), np.zeros((4, 5)), w0="ones")
    with pytest.raises(wnchl.WnchlError, match="unknown input activation"):
        wnchl.make_policy("nchl", (2, 2), np.zeros((4, 5)), input_activation="relu")


def test_nchl_to_wnchl_conversion_keeps_rules_and_behaviour() -> None:
    rng = np.random.default_rng(3)
    sizes = (5, 6, 2)
    nchl = wnchl.make_policy("nchl", sizes, rng.uniform(-1, 1, (13, 5)), task="t")
    conv = nchl.with_model("wnchl", mw=30)
    assert conv.model == "wnchl" and conv.mw == 30 and conv.task == "t"
    np.testing.assert_array_equal(conv.rules, nchl.rules)
    obs = rng.normal(size=(30, 5))
    a, b = nchl.controller(), conv.controller()
    a.reset()
    b.reset()
    diff = max(np.max(np.abs(a.step(o) - b.step(o))) for o in obs)
    assert diff < 1e-10
    back = conv.with_model("nchl")
    assert back.model == "nchl" and back.mw is None
    with pytest.raises(wnchl.WnchlError, match="cannot convert"):
        nchl.with_model("hl")


def test_save_refuses_what_load_would_refuse_and_meta_keys_must_be_strings(tmp_path) -> None:
    from wnchl.policy import Policy

    bad = [  # built around make_policy: a file load_policy refuses must not be written
        Policy(model="wnchl", sizes=(4, 3, 2), rules=np.zeros((9, 5))),  # no mw
        Policy(model="nchl", sizes=(4, 3, 3), rules=np.zeros((9, 5))),  # rules of another net
    ]
    for k, pol in enumerate(bad):
        with pytest.raises(wnchl.WnchlError, match="not saved, the policy is inconsistent"):
            pol.save(tmp_path / f"{k}.policy")
        assert not (tmp_path / f"{k}.policy").exists()
    rules = np.zeros((9, 5))
    with pytest.raises(wnchl.WnchlError, match="JSON-serialisable"):  # save's sort_keys failed
        wnchl.make_policy("nchl", (4, 3, 2), rules, meta={1: 2, "a": 3})
    with pytest.raises(wnchl.WnchlError, match="key 1 is not a string"):  # came back as "1"
        wnchl.make_policy("nchl", (4, 3, 2), rules, meta={"i": {1: 2}})
    meta = {"a": [1, {"b": 2}], "t": "x"}
    wnchl.make_policy("nchl", (4, 3, 2), rules, meta=meta).save(tmp_path / "ok.policy")
    assert wnchl.load_policy(tmp_path / "ok.policy").meta == meta


def test_with_model_refuses_a_window_for_a_model_without_one() -> None:
    pol = wnchl.make_policy("wnchl", (4, 3, 2), np.zeros((9, 5)), mw=2)
    with pytest.raises(wnchl.WnchlError, match="mw goes with model wnchl"):
        pol.with_model("nchl", mw=3)  # was silently dropped
    assert pol.with_model("nchl").mw is None and pol.with_model("wnchl", mw=4).mw == 4
