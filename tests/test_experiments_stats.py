"""The experiments' statistics (numpy) against scipy on known inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats as ss

from wnchl.errors import WnchlError
from wnchl.experiments import stats as st


@pytest.mark.parametrize("df", [1.0, 2.0, 3.0, 7.5, 18.0, 120.0])
def test_t_sf_matches_scipy(df: float) -> None:
    for t in np.linspace(-8, 8, 33):
        assert st.t_sf(float(t), df) == pytest.approx(ss.t.sf(t, df), rel=1e-9, abs=1e-14)


def test_betainc_matches_scipy() -> None:
    import scipy.special as sp

    for a, b in [(0.5, 0.5), (2.0, 3.0), (9.0, 0.5), (40.0, 60.0)]:
        for x in (0.01, 0.2, 0.5, 0.77, 0.99):
            assert st.betainc(a, b, x) == pytest.approx(sp.betainc(a, b, x), rel=1e-10)


@pytest.mark.parametrize("alt", ["two-sided", "greater", "less"])
def test_ttest_matches_scipy(alt: str) -> None:
    rng = np.random.default_rng(3)
    for n1, n2 in [(2, 2), (3, 5), (10, 10), (7, 12)]:
        x, y = rng.normal(1.0, 2.0, n1), rng.normal(0.0, 1.0, n2)
        t, p = st.ttest_ind(x, y, alternative=alt)
        ref = ss.ttest_ind(x, y, alternative=alt)
        assert t == pytest.approx(ref.statistic, rel=1e-12)
        assert p == pytest.approx(ref.pvalue, rel=1e-9)


def test_tost_is_two_scipy_one_sided_tests() -> None:
    rng = np.random.default_rng(4)
    for _ in range(10):
        x, y = rng.normal(100, 10, 10), rng.normal(103, 12, 10)
        bound = 0.1 * np.concatenate([x, y]).mean()
        r = st.tost_relative(x, y, 0.1)
        lo = ss.ttest_ind(x + bound, y, alternative="greater").pvalue
        hi = ss.ttest_ind(x - bound, y, alternative="less").pvalue
        assert r.bound == pytest.approx(bound)
        assert r.pvalue == pytest.approx(max(lo, hi), rel=1e-9)


def test_tost_known_cases() -> None:
    # Identical large samples are equivalent; far-apart ones are not.
    x = np.array([100.0, 101, 99, 100.5, 99.5, 100, 100.2, 99.8])
    assert st.tost_relative(x, x + 0.1).pvalue < 1e-6
    assert st.tost_relative(x, x + 50).pvalue > 0.99
    with pytest.raises(WnchlError):
        st.tost(x, x, bound=0.0)
    with pytest.raises(WnchlError):
        st.tost_relative([1.0], [2.0, 3.0])


def test_rankdata_matches_scipy() -> None:
    v = np.array([3.0, 1, 4, 1, 5, 9, 2, 6, 5, 3, 5])
    np.testing.assert_array_equal(st.rankdata(v), ss.rankdata(v))


def test_u_distribution_counts() -> None:
    for n1, n2 in [(1, 1), (3, 4), (5, 5), (8, 3)]:
        c = np.asarray(st._u_counts(n1, n2))
        assert c.size == n1 * n2 + 1
        assert c.sum() == math.comb(n1 + n2, n1)
        np.testing.assert_array_equal(c, c[::-1])  # U and n1·n2 - U are equally likely


def test_mannwhitneyu_matches_scipy() -> None:
    rng = np.random.default_rng(5)
    cases = [(3, 3), (4, 6), (8, 8), (10, 10), (9, 14), (2, 20)]
    for n1, n2 in cases:
        for shift in (0.0, 0.8, 3.0):
            x, y = rng.normal(shift, 1, n1), rng.normal(0, 1, n2)
            for xs, ys in ((x, y), (np.round(x), np.round(y))):  # without and with ties
                r = st.mannwhitneyu(xs, ys)
                ref = ss.mannwhitneyu(xs, ys)
                assert r.statistic == pytest.approx(ref.statistic)
                assert r.pvalue == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-15)
    x, y = rng.normal(0, 1, 6), rng.normal(1, 1, 7)
    for method in ("exact", "asymptotic"):
        r = st.mannwhitneyu(x, y, method=method)
        assert r.pvalue == pytest.approx(ss.mannwhitneyu(x, y, method=method).pvalue, rel=1e-9)


def test_mannwhitneyu_paper_sized_separation() -> None:
    # 10 vs 10 fully separated: the smallest two-sided p of the normal approximation.
    x, y = np.arange(10.0), np.arange(10.0) + 100
    r = st.mannwhitneyu(x, y)
    assert r.statistic == 0.0
    assert r.pvalue == pytest.approx(ss.mannwhitneyu(x, y).pvalue)
    assert r.pvalue < 0.001


def test_mannwhitney_all_tied_is_no_evidence() -> None:
    from scipy import stats as sps

    from wnchl.experiments.stats import mannwhitneyu

    for a, b in (([5.0, 5.0, 5.0], [5.0, 5.0, 5.0]), ([0.0] * 10, [0.0] * 10)):
        ours = mannwhitneyu(a, b)
        ref = sps.mannwhitneyu(a, b, alternative="two-sided")
        assert ours.pvalue == pytest.approx(ref.pvalue) == 1.0
