"""tools/selection_from_marks.py: its picks on hand-made marks, against a direct count."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

_PATH = Path(__file__).parents[1] / "tools/selection_from_marks.py"
_spec = importlib.util.spec_from_file_location("selection_from_marks", _PATH)
assert _spec and _spec.loader
sel = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sel)


def _run(path: Path, marks: dict[int, list[float]]) -> None:
    path.mkdir(parents=True)
    lines = [
        json.dumps({"mark": m, "scores": s, "mean": float(np.mean(s))}) for m, s in marks.items()
    ]
    (path / "test_scores.jsonl").write_text("\n".join(lines) + "\n")


def test_validated_mark_and_best_of_two_use_one_half_to_pick_and_the_other_to_score(
    tmp_path: Path, capsys
) -> None:
    # seed0: mark 2 is best on the first half, mark 1 on the second; the budget is mark 4.
    s0 = {
        1: [0.0] * 10 + [50.0] * 10,
        2: [40.0] * 10 + [10.0] * 10,
        3: [5.0] * 20,
        4: [20.0] * 10 + [30.0] * 10,
    }
    s1 = {1: [1.0] * 20, 2: [100.0] * 10 + [0.0] * 10, 4: [7.0] * 20}
    _run(tmp_path / "arm/seed0", s0)
    _run(tmp_path / "arm/seed1", s1)
    m0 = sel.read_marks(tmp_path / "arm/seed0")
    # half 1 validates -> mark 2, tested on half 2: 10; half 2 validates -> mark 1, tested: 0
    assert sel.validated_mark(m0, 4) == (5.0, 25.0)
    # at mark 2: half 1 picks seed1 (100 > 40) -> 0; half 2 picks seed0 (10 > 0) -> 40
    m1 = sel.read_marks(tmp_path / "arm/seed1")
    assert sel.best_of_two([m0, m1], 2) == [0.0, 40.0]
    assert sel.best_of_k([m0, m1], 2, 2) == [0.0, 40.0] and sel.best_of_k([m0, m1], 2, 3) == []
    assert sel.nearest_mark([m0, m1], 4 / 3) == 1  # at or below the budget's third
    assert sel.main([str(tmp_path), "--budget", "4"]) == 0
    row = capsys.readouterr().out.splitlines()[-1]
    assert row.startswith("| `arm` | 2 |") and "| 2 | 2 |" in row  # half of 4 is mark 2
    assert sel.main([str(tmp_path), "--budget", "9"]) == 2  # no run reached it


def test_a_race_picks_at_its_mark_on_one_half_and_scores_the_final_mark_on_the_other(
    tmp_path: Path, capsys
) -> None:
    # At mark 1 half 1 prefers seed0 (60 > 10), half 2 prefers seed1 (70 > 0); at mark 4
    # seed0 scores 20 / 30 on the halves, seed1 5 / 90.
    s0 = {1: [60.0] * 10 + [0.0] * 10, 4: [20.0] * 10 + [30.0] * 10}
    s1 = {1: [10.0] * 10 + [70.0] * 10, 4: [5.0] * 10 + [90.0] * 10}
    s2 = {1: [0.0] * 20}  # never reached mark 4: no race includes it
    for name, marks in (("seed0", s0), ("seed1", s1), ("seed2", s2)):
        _run(tmp_path / f"arm/{name}", marks)
    runs = [sel.read_marks(tmp_path / f"arm/seed{i}") for i in range(3)]
    # half 1 picks seed0 at mark 1 -> its second half at 4: 30; half 2 picks seed1 -> 5
    assert sel.race_of_k(runs, 2, 1, 4) == [30.0, 5.0]
    assert sel.race_of_k(runs, 3, 1, 4) == []
    assert sel.main([str(tmp_path), "--budget", "4", "--race", "2", "--race-at", "1"]) == 0
    row = capsys.readouterr().out.splitlines()[-1]
    assert row.startswith("| `arm` | 2 | 2 | 1 | 4 | 5 |") and "| 18 ± 12 |" in row
    assert sel.main([str(tmp_path), "--budget", "4", "--race", "3", "--race-at", "1"]) == 2
