"""Our VSR against the Java simulator on its flat-ground PhaseSin gaits (stated thresholds).

Java's 24 gaits (``../shared/peer-data/vsr_java_gaits_flat.json``, 30 s each) are
chaotic: its own perturbation ensembles span factors. So the test compares ranks
and ranges, never single distances: the worm's main runs, the biped's medians
over a 3-member ensemble (initial x shifted as Java's). The full table (10-member
ensembles, flip-overs) is ``tools/vsr_fidelity.py``; docs/vsr.md shows it.
The mechanics before dyn4j's soft springs failed the biped's thresholds
(ensemble medians in Java's range 5 / 12, Spearman 0.03, 2 Hz biped ×8 Java's);
without dyn4j's continuous collision pass the 2 Hz biped walked 0.3x Java's.
"""

import json
import os

import numpy as np
import pytest
from scipy.stats import spearmanr

from wnchl.tasks.vsr.fidelity import run_gait

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATHS = [
    os.path.join(ROOT, "..", "shared", "peer-data", "vsr_java_gaits_flat.json"),
    "/work/shared/peer-data/vsr_java_gaits_flat.json",
]
JAVA = next((p for p in PATHS if os.path.exists(p)), None)
OFFSETS = (0.0, 1e-6, -1e-3)  # three of Java's ensemble shifts (m)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(JAVA is None, reason="Java peer data (shared/peer-data) not present"),
]


def _runs(shape):
    with open(JAVA, encoding="utf-8") as fh:
        return [r for r in json.load(fh)["runs"] if r["shape"] == shape]


def _in_range(r, d):
    ens = r["perturbation_ensemble"]
    return ens["min"] <= d <= ens["max"]


def test_worm_ranks_and_ranges_as_java():
    runs = _runs("worm")
    ours = [run_gait("worm", r["f"], r["phi"])[0] for r in runs]
    rho = spearmanr(ours, [r["distance"] for r in runs])[0]
    assert rho >= 0.9
    assert sum(_in_range(r, d) for r, d in zip(runs, ours, strict=True)) >= 7


def test_biped_ranks_ranges_and_speed_as_java():
    # Today (3-member medians): Spearman 0.60, medians in range 10 / 12, main runs in
    # range 9 / 12, 2 Hz 2.8 m vs Java's 3.9 m. Without dyn4j's CCD pass: Spearman
    # 0.38, 2 Hz 1.2 m; the old mechanics: medians in range 5 / 12, Spearman 0.03,
    # 2 Hz x8 (10-member ensembles, tools/vsr_fidelity.py).
    runs = _runs("biped")
    dist = np.array([[run_gait("biped", r["f"], r["phi"], o)[0] for o in OFFSETS] for r in runs])
    med = np.median(dist, axis=1)
    java_med = [r["perturbation_ensemble"]["median"] for r in runs]
    assert spearmanr(med, java_med)[0] >= 0.5
    assert sum(_in_range(r, m) for r, m in zip(runs, med, strict=True)) >= 9
    assert sum(_in_range(r, d) for r, d in zip(runs, dist[:, 0], strict=True)) >= 7
    fast = [i for i, r in enumerate(runs) if r["f"] == 2.0]
    ratio = np.mean(med[fast]) / np.mean([java_med[i] for i in fast])
    assert 0.5 <= ratio <= 2.0
