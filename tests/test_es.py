"""Strategies: update formulas on hand-computed examples, ask/tell determinism, and
improvement on an analytic objective (fails if an update has the wrong sign)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wnchl.errors import ConfigError
from wnchl.es import CMAES, ES1, ES2, PGPE, OpenAIES, RandomSearch, centred_ranks, make_strategy
from wnchl.es.random import random_genomes
from wnchl.seeding import rng_for


def test_centred_ranks_known_values() -> None:
    r = centred_ranks(np.array([3.0, 1.0, 2.0, 10.0]))
    assert np.allclose(r, [1 / 6, -1 / 2, -1 / 6, 1 / 2])
    assert np.allclose(centred_ranks(np.array([5.0, 5.0, 5.0])), [-0.5, 0.0, 0.5])  # stable ties
    r = centred_ranks(np.random.default_rng(1).normal(size=11))
    assert r.min() == -0.5 and r.max() == 0.5 and abs(r.sum()) < 1e-12


class _FixedNoiseES2(ES2):
    def noise(self, state):
        return np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def test_es2_update_matches_hand_computed_example() -> None:
    es = _FixedNoiseES2(popsize=4, sigma=0.1, lr=0.2)
    state = es.init(0, 2)
    theta0 = state.theta.copy()
    pop, state = es.ask(state)
    assert np.allclose(pop, theta0 + 0.1 * es.noise(state))
    new, metrics = es.tell(state, pop, np.array([1.0, 2.0, 3.0, 4.0]))
    # ranks [-1/2, -1/6, 1/6, 1/2]; Σ r ε = [-2/3, -2/3]; lr/(mσ) = 0.2/0.4 = 0.5
    assert np.allclose(new.theta - theta0, [-1 / 3, -1 / 3])
    assert new.lr == pytest.approx(0.2 * 0.995) and new.sigma == pytest.approx(0.1 * 0.999)
    assert metrics == {"sigma": 0.1, "lr": 0.2} and new.generation == 1


def test_es2_random_update_equals_naive_formula_and_pairs_are_antithetic() -> None:
    es = ES2(popsize=6, sigma=0.3, lr=0.05)
    state = es.init(7, 5)
    pop, state = es.ask(state)
    eps = (pop - state.theta) / state.sigma
    assert np.allclose(eps[:3], -eps[3:])
    f = np.array([0.3, -1.0, 2.0, 0.0, 5.0, 1.0])
    new, _ = es.tell(state, pop, f)
    order = sorted(range(6), key=lambda i: f[i])
    rank = {i: k / 5 - 0.5 for k, i in enumerate(order)}
    step = sum(rank[i] * eps[i] for i in range(6)) * 0.05 / (6 * 0.3)
    assert np.allclose(new.theta, state.theta + step)


def test_es2_decay_stops_at_the_floors() -> None:
    es = ES2(popsize=2, sigma=0.0101, lr=0.00101, lr_decay=0.5, sigma_decay=0.5)
    s = es.init(0, 1)
    for _ in range(3):
        pop, s = es.ask(s)
        s, _ = es.tell(s, pop, np.array([0.0, 1.0]))
    assert s.lr == pytest.approx(0.00101 * 0.5) and s.sigma == pytest.approx(0.0101 * 0.5)


def test_es1_keeps_the_elite_and_averages_the_best_quarter() -> None:
    es = ES1(popsize=8, sigma=0.5)
    assert es.parents == 2
    s = es.init(3, 3)
    pop0, s = es.ask(s)
    assert pop0.shape == (8, 3) and np.all(np.abs(pop0) <= 1)
    f0 = np.array([0.0, 5.0, 1.0, 7.0, 2.0, 3.0, 4.0, 6.0])
    s, _ = es.tell(s, pop0, f0)
    assert np.allclose(s.mean, (pop0[3] + pop0[7]) / 2)
    assert np.array_equal(s.elite, pop0[3]) and s.elite_fitness == 7.0
    pop1, s = es.ask(s)
    assert pop1.shape == (7, 3)  # the elite is carried over, not re-evaluated
    f1 = np.array([1.0, 6.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    s, _ = es.tell(s, pop1, f1)
    assert np.array_equal(s.elite, pop0[3]) and s.elite_fitness == 7.0
    assert np.allclose(s.mean, (pop0[3] + pop1[1]) / 2)
    # Offspring are g_mean + σ N(0, I).
    big = ES1(popsize=4001, sigma=0.5)
    st = big.init(0, 2)
    p, st = big.ask(st)
    st, _ = big.tell(st, p, -np.sum(p**2, axis=1))
    p2, _ = big.ask(st)
    z = (p2 - st.mean) / 0.5
    assert np.allclose(z.mean(axis=0), 0, atol=0.06) and np.allclose(z.std(axis=0), 1, atol=0.05)


def test_es1_elite_reevaluation_averages_the_elite_fitness() -> None:
    es = ES1(popsize=4, sigma=0.5, parents=1, elite_reeval=True)
    s = es.init(0, 2)
    pop0, s = es.ask(s)
    s, _ = es.tell(s, pop0, np.array([0.0, 9.0, 1.0, 2.0]))
    assert np.array_equal(s.elite, pop0[1]) and (s.elite_fitness, s.elite_evals) == (9.0, 1)
    pop1, s = es.ask(s)
    assert pop1.shape == (4, 2) and np.array_equal(pop1[0], pop0[1])  # the elite, again
    s, stats = es.tell(s, pop1, np.array([3.0, 4.0, 5.0, 1.0]))
    # The lucky 9 is averaged with the new 3: 6 still beats the offspring's best (5).
    assert np.array_equal(s.elite, pop0[1]) and (s.elite_fitness, s.elite_evals) == (6.0, 2)
    assert (stats["elite_fitness"], stats["elite_evals"]) == (6.0, 2)  # logged per generation
    pop2, s = es.ask(s)
    s, _ = es.tell(s, pop2, np.array([0.0, 1.0, 5.5, 1.0]))
    # (2 * 6 + 0) / 3 = 4 < 5.5: the elite is replaced and its count restarts.
    assert np.array_equal(s.elite, pop2[2]) and (s.elite_fitness, s.elite_evals) == (5.5, 1)
    assert np.array_equal(s.mean, pop2[2])


def test_es1_can_recommend_its_mean_and_searches_alike_either_way() -> None:
    elite = ES1(popsize=6, sigma=0.3, parents=2)
    mean = ES1(popsize=6, sigma=0.3, parents=2, recommend="mean")
    assert (elite.recommended_kind(), mean.recommended_kind()) == ("elite", "mean")
    a, b = elite.init(1, 3), mean.init(1, 3)
    assert mean.recommended(b) is None  # nothing told yet
    rng = np.random.default_rng(0)
    for _ in range(4):
        pa, a = elite.ask(a)
        pb, b = mean.ask(b)
        assert np.array_equal(pa, pb)
        f = rng.standard_normal(len(pa))
        a, _ = elite.tell(a, pa, f)
        b, _ = mean.tell(b, pb, f)
    assert np.array_equal(elite.recommended(a), a.elite)
    assert np.array_equal(mean.recommended(b), b.mean) and not np.array_equal(b.mean, b.elite)
    with pytest.raises(ConfigError, match="recommend must be one of elite, mean, got 'best'"):
        ES1(recommend="best")


def test_es1_sigma_schedule_shrinks_the_offspring_spread_down_to_its_floor() -> None:
    fixed = ES1(popsize=5, sigma=0.4)
    es = ES1(popsize=5, sigma=0.4, sigma_decay=0.5, sigma_min=0.12)
    s, r = es.init(2, 3), fixed.init(2, 3)
    sigmas = []
    rng = np.random.default_rng(1)
    for _ in range(4):
        pop, s = es.ask(s)
        ref, r = fixed.ask(r)
        if s.mean is not None:
            # The same noise draw, scaled by the scheduled σ instead of the fixed one.
            assert np.allclose((pop - s.mean) / s.sigma, (ref - r.mean) / r.sigma)
        f = rng.standard_normal(len(pop))
        sigmas.append(s.sigma)
        s, _ = es.tell(s, pop, f)
        r, _ = fixed.tell(r, ref, f)
    # 0.4 -> 0.2 -> max(0.12, 0.1): the floor holds once reached.
    assert sigmas == [0.4, 0.2, 0.12, 0.12] and s.sigma == 0.12 and r.sigma == 0.4
    with pytest.raises(ConfigError, match="sigma_decay must be in"):
        ES1(sigma_decay=1.5)
    with pytest.raises(ConfigError, match=r"sigma_min \(0.5\) must not exceed sigma \(0.4\)"):
        ES1(sigma=0.4, sigma_decay=0.9, sigma_min=0.5)
    assert make_strategy("es1", sigma_decay=0.99, sigma_min=0.05).sigma_min == 0.05
    # Without a floor σ shrinks towards 0 but never reaches it (a checkpoint refuses 0).
    tiny = ES1(popsize=3, sigma=1e-300, sigma_decay=1e-10)
    t = tiny.init(0, 2)
    for _ in range(2):
        pop, t = tiny.ask(t)
        t, _ = tiny.tell(t, pop, np.arange(len(pop), dtype=float))
    assert t.sigma == np.finfo(np.float64).tiny


def test_ask_is_a_function_of_seed_and_generation() -> None:
    for es in (ES1(popsize=6), ES2(popsize=6), CMAES(popsize=6), RandomSearch(popsize=6)):
        a, _ = es.ask(es.init(5, 4))
        b, _ = es.ask(es.init(5, 4))
        c, _ = es.ask(es.init(6, 4))
        assert np.array_equal(a, b) and not np.array_equal(a, c), es.name


def _sphere(pop: np.ndarray) -> np.ndarray:
    return -np.sum((pop - 0.5) ** 2, axis=1)


def _centre(state) -> np.ndarray:
    for attr in ("theta", "mean"):
        v = getattr(state, attr, None)
        if v is not None:
            return np.asarray(v)
    raise AssertionError


@pytest.mark.parametrize(
    "name,kw,gens",
    [
        ("es1", dict(popsize=20, sigma=0.1), 30),
        ("es2", dict(popsize=20, sigma=0.1, lr=0.2), 60),
        ("cmaes", dict(popsize=10, sigma=0.3), 30),
        ("sep-cmaes", dict(popsize=10, sigma=0.3), 30),
    ],
)
def test_each_strategy_improves_on_a_sphere(name: str, kw: dict, gens: int) -> None:
    es = make_strategy(name, **kw)
    dim = 8
    s = es.init(0, dim)
    start = None
    for _ in range(gens):
        pop, s = es.ask(s)
        s, _ = es.tell(s, pop, _sphere(pop))
        if start is None:
            start = _sphere(_centre(s)[None])[0]
    end = _sphere(_centre(s)[None])[0]
    # The centre's squared distance to the optimum must shrink at least 4x
    # (a flipped update sign moves it away instead).
    assert end > start / 4, (name, start, end)


def _run(es, state, gens: int, f=None):
    f = f or _sphere
    for _ in range(gens):
        pop, state = es.ask(state)
        state, _ = es.tell(state, pop, f(pop))
    return state


def _arrays(state) -> dict:
    d = dataclasses.asdict(state)
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(a[k], b[k]) if isinstance(a[k], np.ndarray) else a[k] == b[k] for k in a
    )


ALL = [
    ("es1", dict(popsize=8)),
    ("es1", dict(popsize=8, elite_reeval=True)),
    ("es2", dict(popsize=8)),
    ("cmaes", dict(popsize=8)),
    ("sep-cmaes", dict(popsize=8)),
    ("pgpe", dict(popsize=8)),
    ("openai-es", dict(popsize=8)),
    ("random", dict(popsize=8)),
]


@pytest.mark.parametrize("name,kw", ALL)
def test_states_are_values_and_tell_counts_each_generation_once(name: str, kw: dict) -> None:
    es = make_strategy(name, **kw)
    s = _run(es, es.init(2, 5), 3)
    assert s.generation == 3
    before = _arrays(s)
    pop, s1 = es.ask(s)
    a, _ = es.tell(s1, pop, _sphere(pop))
    b, _ = es.tell(s1, pop, _sphere(pop))
    # ask and tell never change the state they are given; the same inputs give the same state.
    assert _same(_arrays(s), before) and _same(_arrays(a), _arrays(b))
    assert a.generation == 4 and dataclasses.is_dataclass(a)
    for v in dataclasses.asdict(a).values():  # plain numbers and arrays only: no live objects
        assert v is None or isinstance(v, int | float | np.ndarray), (name, type(v))


@pytest.mark.parametrize("name,kw", ALL)
def test_a_warm_start_centres_the_first_generation_on_the_start_genome(name: str, kw: dict) -> None:
    es = make_strategy(name, **kw)
    x0 = np.linspace(-3.0, 3.0, 6)  # far from every default start (U(-1, 1), N(0, I), 0)
    fresh = es.init(4, 6)
    if name == "random":
        with pytest.raises(ConfigError, match="no start point"):
            es.start_at(fresh, x0)
        return
    s = es.start_at(fresh, x0)
    pop, _ = es.ask(s)
    cold, _ = es.ask(fresh)
    assert pop.shape == cold.shape  # a warm start costs no extra evaluation
    if name == "es1":
        # The start genome itself is evaluated, then m - 1 mutants at distance σ.
        assert np.array_equal(pop[0], x0)
        spread = np.linalg.norm(pop[1:] - x0, axis=1) / np.sqrt(6)
        assert np.all(spread < 4 * es.sigma)
    else:
        # Antithetic or Gaussian samples around the start: their mean is the start.
        tol = 1e-12 if name in ("es2", "pgpe", "openai-es") else 0.6  # cmaes: 8 draws, σ 0.35
        assert np.allclose(pop.mean(axis=0), x0, atol=tol)
    assert not np.allclose(cold.mean(axis=0), x0, atol=1.0)
    # A warm start is for a new run only, and takes one finite genome of the right length.
    s1, _ = es.tell(s, pop, _sphere(pop))
    with pytest.raises(ConfigError, match="new run"):
        es.start_at(s1, x0)
    with pytest.raises(ConfigError, match="6 finite numbers"):
        es.start_at(fresh, x0[:5])
    with pytest.raises(ConfigError, match="6 finite numbers"):
        es.start_at(fresh, np.full(6, np.nan))


@pytest.mark.parametrize("name,kw", ALL)
def test_each_generation_draws_fresh_noise(name: str, kw: dict) -> None:
    # Catches a noise key that drops the generation (issue 14's mutation): the
    # samples' deviations from the centre would then repeat from one generation to
    # the next (up to the slowly changing σ / covariance).
    es = make_strategy(name, **kw)
    s = _run(es, es.init(0, 40), 2)
    devs = []
    for _ in range(2):
        pop, s = es.ask(s)
        centre = next(
            (getattr(s, k) for k in ("mean", "theta", "center") if hasattr(s, k)), np.zeros(40)
        )
        devs.append((pop[-6:] - centre).ravel())  # the last rows: never the re-evaluated elite
        s, _ = es.tell(s, pop, _sphere(pop))
    corr = np.corrcoef(devs[0], devs[1])[0, 1]
    assert abs(corr) < 0.3, (name, corr)


@pytest.mark.parametrize("name,kw", ALL)
def test_no_strategy_touches_numpy_global_random_state(name: str, kw: dict) -> None:
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    es = make_strategy(name, **kw)
    _run(es, es.init(0, 3), 2)
    assert np.array_equal(np.random.get_state()[1], before)


def _rastrigin(pop: np.ndarray) -> np.ndarray:
    x = pop - 0.5
    return -(10 * x.shape[1] + np.sum(x**2 - 10 * np.cos(2 * np.pi * x), axis=1))


@pytest.mark.parametrize(
    "name,kw",
    [
        ("pgpe", dict(popsize=40, max_speed=0.05)),
        ("openai-es", dict(popsize=40, sigma=0.1, lr=0.05, weight_decay=0.0)),
        ("sep-cmaes", dict(popsize=20, sigma=1.0)),
        ("cmaes", dict(popsize=20, sigma=1.0)),
    ],
)
def test_new_strategies_converge_on_sphere_and_rastrigin(name: str, kw: dict) -> None:
    # 10-D, optimum at 0.5: the sphere value of the recommended solution must fall 100x;
    # on Rastrigin (start > 50) it must end in a basin near the optimum (< 12, i.e. at
    # most a few coordinates one local minimum away).
    for f, check in (
        (_sphere, lambda start, end: end < start / 100),
        (_rastrigin, lambda start, end: start > 50 and end < 12),
    ):
        es = make_strategy(name, **kw)
        s = es.init(0, 10)
        start = -f(es.recommended(s)[None])[0]
        s = _run(es, s, 300, f)
        end = -f(es.recommended(s)[None])[0]
        assert check(start, end), (name, f.__name__, start, end)


def _naive_pgpe_step(center, stdev, velocity, eps, fitness, *, lr, momentum, max_speed, slr, cap):
    """pgpelib's compute_reinforce_update + ClipUp, one direction at a time."""
    h = len(eps)
    order = sorted(range(2 * h), key=lambda i: fitness[i])
    rank = [0.0] * (2 * h)
    for k, i in enumerate(order):
        rank[i] = k / (2 * h - 1) - 0.5
    base = sum(rank) / (2 * h)
    g_mu = np.zeros_like(center)
    g_s = np.zeros_like(center)
    for i in range(h):
        delta = stdev * eps[i]
        g_mu += delta * (rank[i] - rank[h + i]) * 0.5
        g_s += ((rank[i] + rank[h + i]) / 2 - base) * (delta**2 - stdev**2) / stdev
    g_mu, g_s = g_mu / h, g_s / h
    v = momentum * velocity + lr * g_mu / np.linalg.norm(g_mu)
    if np.linalg.norm(v) > max_speed:
        v = v / np.linalg.norm(v) * max_speed
    new_s = np.clip(stdev + slr * g_s, stdev * (1 - cap), stdev * (1 + cap))
    return center + v, new_s, v


def test_pgpe_update_equals_a_naive_pgpelib_style_loop() -> None:
    es = PGPE(popsize=10, max_speed=0.3, lr=0.2, momentum=0.8, sigma_lr=0.15)
    s = es.init(3, 6)
    assert np.allclose(s.stdev, 15 * 0.3 / np.sqrt(6)) and es.lr == 0.2
    rng = np.random.default_rng(5)
    for _ in range(4):
        pop, s = es.ask(s)
        delta = pop[:5] - s.center
        assert np.allclose(pop[5:] - s.center, -delta)  # antithetic pairs
        f = rng.normal(size=10)
        want = _naive_pgpe_step(
            s.center,
            s.stdev,
            s.velocity,
            delta / s.stdev,
            f,
            lr=0.2,
            momentum=0.8,
            max_speed=0.3,
            slr=0.15,
            cap=0.2,
        )
        s, _ = es.tell(s, pop, f)
        assert np.allclose(s.center, want[0]) and np.allclose(s.stdev, want[1])
        assert np.allclose(s.velocity, want[2])
        assert np.linalg.norm(s.velocity) <= 0.3 + 1e-12  # ClipUp's bound


def test_openai_es_update_equals_a_naive_adam_with_weight_decay() -> None:
    es = OpenAIES(popsize=6, sigma=0.2, lr=0.03, weight_decay=0.01, beta1=0.8, beta2=0.99)
    s = es.init(1, 4)
    theta, m, v = s.theta.copy(), np.zeros(4), np.zeros(4)
    rng = np.random.default_rng(2)
    for t in range(1, 5):
        pop, s = es.ask(s)
        eps = (pop - theta) / 0.2
        assert np.allclose(eps[:3], -eps[3:])
        f = rng.normal(size=6)
        order = np.argsort(f)
        r = np.empty(6)
        r[order] = np.arange(6) / 5 - 0.5
        g = sum(r[i] * eps[i] for i in range(6)) / 6 - 0.01 * theta
        m = 0.8 * m + 0.2 * g
        v = 0.99 * v + 0.01 * g * g
        theta = theta + 0.03 * np.sqrt(1 - 0.99**t) / (1 - 0.8**t) * m / (np.sqrt(v) + 1e-8)
        s, _ = es.tell(s, pop, f)
        assert np.allclose(s.theta, theta) and np.allclose(s.m, m) and np.allclose(s.v, v)


def _purecma():
    return pytest.importorskip("cma", reason="cma (the test oracle) is not installed").purecma


def test_full_cmaes_equals_purecma_step_by_step() -> None:
    # cma.purecma is Hansen's reference implementation of the tutorial's algorithm.
    # Both are told the same samples and fitness; the state must agree at every step
    # (eigendecompositions included: the lazy gap is ~1 generation here).
    pcma = _purecma()
    n, lam = 6, 8
    es = CMAES(popsize=lam, sigma=0.3, init_range=1.0)
    s = es.init(4, n)
    ref = pcma.CMAES(list(s.mean), 0.3, popsize=lam)
    assert ref.params.lam == lam and es.params(n).mu == ref.params.mu
    assert np.isclose(es.params(n).lazy_gap_evals, ref.params.lazy_gap_evals)
    for _ in range(25):
        ref.ask()  # purecma decomposes C here when the lazy gap has passed
        pop, s = es.ask(s)
        f = -np.sum((pop - 0.5) ** 2 * np.arange(1, n + 1), axis=1)  # an ellipsoid
        s, _ = es.tell(s, pop, f)
        ref.tell([list(x) for x in pop], list(-f))
        assert np.allclose(s.mean, ref.xmean, rtol=1e-10, atol=1e-12)
        assert np.isclose(s.sigma, ref.sigma, rtol=1e-10)
        assert np.allclose(s.ps, ref.ps, rtol=1e-9, atol=1e-12)
        assert np.allclose(s.pc, ref.pc, rtol=1e-9, atol=1e-12)
        assert np.allclose(s.C, np.array(ref.C), rtol=1e-9, atol=1e-14)
    assert s.eig_eval > 0  # decompositions did happen


def test_sep_cmaes_equals_purecma_restricted_to_a_diagonal() -> None:
    # sep-CMA-ES = CMA-ES whose C keeps only its diagonal, with c1 and c_mu scaled by
    # (N + 2) / 3 (Ros & Hansen 2008): purecma with those rates, its off-diagonal
    # entries zeroed after each tell and C decomposed before each ask.
    pcma = _purecma()
    n, lam = 7, 10
    es = make_strategy("sep-cmaes", popsize=lam, sigma=0.4)
    s = es.init(1, n)
    ref = pcma.CMAES(list(s.mean), 0.4, popsize=lam)
    ref.params.c1 *= (n + 2) / 3
    ref.params.cmu = min(1 - ref.params.c1, ref.params.cmu * (n + 2) / 3)
    ref.params.lazy_gap_evals = 0
    par = es.params(n)
    assert np.isclose(par.c1, ref.params.c1) and np.isclose(par.cmu, ref.params.cmu)
    for _ in range(30):
        ref.ask()
        pop, s = es.ask(s)
        f = -np.sum((pop + 0.3) ** 2 * np.geomspace(1, 30, n), axis=1)
        s, _ = es.tell(s, pop, f)
        ref.tell([list(x) for x in pop], list(-f))
        for i in range(n):
            for j in range(n):
                if i != j:
                    ref.C[i][j] = 0.0
        assert np.allclose(s.mean, ref.xmean, rtol=1e-10, atol=1e-12)
        assert np.isclose(s.sigma, ref.sigma, rtol=1e-10)
        assert np.allclose(s.diag_c, np.diag(np.array(ref.C)), rtol=1e-9)
    assert not np.allclose(s.diag_c, s.diag_c[0])  # the ellipsoid's scales were learned


def test_cmaes_samples_have_the_state_covariance() -> None:
    es = CMAES(popsize=4000, sigma=0.5)
    s = es.init(0, 3)
    c = np.array([[2.0, 0.6, 0.0], [0.6, 1.0, -0.3], [0.0, -0.3, 0.5]])
    ev, b = np.linalg.eigh(c)
    s = dataclasses.replace(s, C=c, B=b, eigvals=ev, mean=np.array([1.0, 2.0, 3.0]))
    pop, _ = es.ask(s)
    assert np.allclose(pop.mean(axis=0), [1, 2, 3], atol=0.05)
    assert np.allclose(np.cov(pop.T), 0.25 * c, atol=0.04)
    sep = make_strategy("sep-cmaes", popsize=4000, sigma=0.5)
    t = dataclasses.replace(sep.init(0, 3), diag_c=np.array([4.0, 1.0, 0.25]))
    pop, _ = sep.ask(t)
    assert np.allclose(pop.std(axis=0), [1.0, 0.5, 0.25], rtol=0.05)


def test_cmaes_default_popsize_follows_the_tutorial() -> None:
    assert make_strategy("cmaes", dim=1104).popsize == 4 + int(3 * np.log(1104)) == 25
    es = make_strategy("sep-cmaes")
    es.init(0, 10)
    assert es.popsize == 10


def test_random_search_never_moves_and_draws_uniform() -> None:
    es = RandomSearch(popsize=500)
    s = es.init(0, 4)
    p0, s = es.ask(s)
    s, _ = es.tell(s, p0, _sphere(p0))
    p1, _ = es.ask(s)
    assert np.all(np.abs(p1) <= 1) and abs(p1.mean()) < 0.05 and not np.array_equal(p0, p1)
    assert abs(p1.var() - 1 / 3) < 0.02  # U(-1, 1)


def test_random_policies_have_rules_in_unit_box() -> None:
    import wnchl
    from wnchl.es import random_policies

    pols = random_policies("nchl", (3, 4, 2), 5, seed=1)
    g = np.stack([p.genome() for p in pols])
    assert g.shape == (5, wnchl.genome_size("nchl", (3, 4, 2), False))
    assert np.array_equal(g, random_genomes(5, g.shape[1], seed=1))
    assert np.all(np.abs(g) <= 1) and np.all(np.abs(np.stack([p.rules for p in pols])) <= 1)
    hl = random_policies("hl", (3, 4, 2), 2, seed=1, eta=0.1)
    assert np.all(hl[0].rules[:, 0] == 0.1)


def test_bad_strategy_settings_raise_config_errors() -> None:
    with pytest.raises(ConfigError, match="unknown strategy"):
        make_strategy("es3")
    with pytest.raises(ConfigError, match="even"):
        make_strategy("es2", popsize=7)
    with pytest.raises(ConfigError, match="does not take lr"):
        make_strategy("es1", lr=0.1)
    with pytest.raises(ConfigError, match="sigma"):
        make_strategy("es1", sigma=-1.0)


def test_rng_for_streams_are_independent() -> None:
    a = rng_for(0, 1, 2).random(3)
    assert np.array_equal(a, rng_for(0, 1, 2).random(3))
    assert not np.array_equal(a, rng_for(0, 2, 1).random(3))


@pytest.mark.parametrize(
    "name,kw",
    [
        ("es1", dict(popsize=16, sigma=0.2)),
        ("es2", dict(popsize=16, sigma=0.1, lr=0.1)),
        ("cmaes", dict(popsize=16, sigma=0.2)),
    ],
)
def test_each_strategy_learns_the_toy_controller_task(name: str, kw: dict) -> None:
    from test_es_toytask import register_toy

    import wnchl
    from wnchl.evaluate import EvalSpec, evaluate_population
    from wnchl.parallel import make_backend

    register_toy()
    backend = make_backend("serial", EvalSpec(task="toy-target", model="nchl", episodes=2))
    dim = wnchl.genome_size("nchl", (3, 4, 2), False)

    def centre_fitness(state) -> float:
        c = np.stack([_centre(state)] * 8)
        return float(evaluate_population(backend, c, seed=99, generation=0, episodes=1)[0].mean())

    es = make_strategy(name, **kw)
    s = es.init(0, dim)
    for gen in range(15):
        pop, s = es.ask(s)
        f, _, _ = evaluate_population(backend, pop, seed=0, generation=gen, episodes=2)
        s, _ = es.tell(s, pop, f)
        if gen == 0:
            start = centre_fitness(s)
    end = centre_fitness(s)
    # Fitness is -Σ squared error over 8 steps: the centre's error must at least halve
    # (a do-nothing controller scores about -2.1; a wrong update sign drives it below -6).
    assert start < -1.0 and end > start / 2, (start, end)


_ANT_SHORT = dict(steps=60, pop=16, gens=8)


def _short_ant_run(name: str, kw: dict, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(test scores of the recommended solution, of 8 random NcHL policies) on 6 fixed
    60-step episodes after 8 generations of 16 (a few seconds on a free core)."""
    import wnchl
    from wnchl.es import random_policies
    from wnchl.evaluate import EvalSpec, eval_seeds, evaluate_policy
    from wnchl.parallel import make_backend

    steps = _ANT_SHORT["steps"]
    spec = EvalSpec(task="ant-medium", model="nchl", max_steps=steps)
    backend = make_backend("serial", spec, 1, None)
    task = spec.make_task()
    dim = wnchl.genome_size("nchl", tuple(task.sizes), False)
    es = make_strategy(name, dim=dim, popsize=_ANT_SHORT["pop"], **kw)
    s = es.init(0, dim)
    from wnchl.evaluate import evaluate_population

    try:
        for gen in range(_ANT_SHORT["gens"]):
            pop, s = es.ask(s)
            f, _, _ = evaluate_population(backend, pop, seed=0, generation=gen, episodes=1)
            s, _ = es.tell(s, pop, sign * f)
    finally:
        backend.close()
    seeds = eval_seeds(7, 6)
    pol = wnchl.policy_from_genome(es.recommended(s), **spec.policy_kwargs(task))
    ours = evaluate_policy(pol, task, seeds, max_steps=steps)
    rnd = random_policies("nchl", tuple(task.sizes), 8, seed=3)
    return ours, np.array([evaluate_policy(p, task, seeds, max_steps=steps).mean() for p in rnd])


ANT_KW = {
    "pgpe": dict(max_speed=1.0),
    "openai-es": dict(lr=0.1),
    "sep-cmaes": dict(sigma=0.3, init_std=1.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ANT_KW))
def test_a_short_ant_run_improves_on_random_policies(name: str) -> None:
    # Random NcHL policies (rules U(-1, 1)) average about -1 on these episodes; the
    # learned solution must beat their mean, and do so on most episodes.
    ours, rnd = _short_ant_run(name, ANT_KW[name])
    assert ours.mean() > rnd.mean() + 3, (name, ours, rnd.mean())
    assert np.mean(ours > rnd.mean()) >= 2 / 3, (name, ours)


@pytest.mark.slow
def test_the_short_ant_run_fails_when_the_strategy_minimises() -> None:
    # The control that shows the test above can fail: the same PGPE run told -fitness.
    ours, rnd = _short_ant_run("pgpe", ANT_KW["pgpe"], sign=-1.0)
    assert ours.mean() < rnd.mean()
