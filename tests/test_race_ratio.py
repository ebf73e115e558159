"""tools/race_ratio.py: each finished race's score is its picked search's last held-out
mark, and the ratio is of the means over the seeds both models finished."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

_PATH = Path(__file__).parents[1] / "tools/race_ratio.py"
_spec = importlib.util.spec_from_file_location("race_ratio", _PATH)
assert _spec and _spec.loader
rr = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rr)


def _race(root: Path, seed: int, picked: int, marks: dict[int, float], done: bool = True):
    """A race directory: the picked search's held-out marks (std 10), and its pick."""
    d = root / f"seed{seed}"
    search = d / f"search{picked}"
    search.mkdir(parents=True)
    other = d / f"search{1 - picked}"  # the other search, stopped at the cut, higher
    other.mkdir()
    (other / "test_scores.jsonl").write_text(json.dumps({"mark": 4, "mean": 9e9, "std": 0}) + "\n")
    lines = [json.dumps({"mark": m, "mean": v, "std": 10.0}) for m, v in marks.items()]
    (search / "test_scores.jsonl").write_text("\n".join(lines) + "\n")
    if done:
        (d / "pick.json").write_text(json.dumps({"picked_index": picked, "policies": []}))


def test_the_ratio_is_of_the_means_over_the_seeds_both_finished(tmp_path: Path, capsys):
    n, w = tmp_path / "nchl", tmp_path / "wnchl"
    _race(n, 0, 1, {4: 500.0, 12: 1000.0})
    _race(n, 1, 0, {4: 300.0, 12: 1200.0})
    _race(n, 2, 0, {4: 100.0, 12: 2000.0})  # WNcHL's seed 2 is unfinished: left out
    _race(w, 0, 0, {4: 400.0, 12: 900.0, 8: 950.0})  # the last mark, not the best
    _race(w, 1, 1, {12: 1100.0})
    _race(w, 2, 1, {12: 5.0}, done=False)
    got = rr.race_scores(n)
    assert got == {0: (1000.0, 10.0, 12), 1: (1200.0, 10.0, 12), 2: (2000.0, 10.0, 12)}
    assert sorted(rr.race_scores(w)) == [0, 1]
    assert rr.main([str(n), str(w)]) == 0
    out = capsys.readouterr().out
    assert "| 0 | 1000.0 ± 10.0 | 900.0 ± 10.0 | 0.90 |" in out
    assert "| 1 | 1200.0 ± 10.0 | 1100.0 ± 10.0 | 0.92 |" in out
    assert "| mean of 2 | 1100 ± 141 | 1000 ± 141 | **0.91** |" in out
    assert "one model only: seeds 2" in out
