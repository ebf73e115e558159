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
