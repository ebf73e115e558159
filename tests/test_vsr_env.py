"""VSR robots, sensors, physics and episodes (short episodes: this file runs in seconds)."""

import math

import numpy as np
import pytest

import wnchl
from wnchl.errors import WnchlError
from wnchl.tasks import make_task, rollout
from wnchl.tasks.vsr import env as vsr_env
from wnchl.tasks.vsr.env import VSREnv, train_terrain_seed
from wnchl.tasks.vsr.robot import make_robot, parse_shape, preset_robot
from wnchl.tasks.vsr.voxel import (
    ROBOT_COLLISION,
    SIDE,
    spring_anchors,
    spring_effective_masses,
    spring_ranges,
)

# Paper input counts (VSR.md) and our NcHL effective genome sizes (docs/models.md, eta fixed).
COUNTS = {
    "vsr-worm-low": (3, 7, 42),
    "vsr-worm-medium": (28, 7, 217),
    "vsr-worm-high": (31, 7, 238),
    "vsr-biped-low": (8, 10, 86),
    "vsr-biped-medium": (20, 10, 170),
    "vsr-biped-high": (29, 10, 233),
}


@pytest.mark.parametrize("name", sorted(COUNTS))
def test_preset_sizes_and_counts(name):
    n_in, n_out, genome = COUNTS[name]
    task = make_task(name)
    assert task.sizes == (n_in, n_in, n_out)
    assert task.fixed_eta == 0.1
    assert task.max_steps == 3600 and task.dt == pytest.approx(1 / 60)
    env = task.make_env(0)
    assert (env.observation_size, env.action_size) == (n_in, n_out)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (n_in,)
    assert wnchl.genome_size("nchl", task.sizes, fixed_eta=True) == genome


def test_sensor_layout_by_hand():
    # Biped high: a on all, t on feet, v on the top row, l on the right column.
    r = preset_robot("biped", "high")
    by_voxel = dict(zip(r.voxels, r.sensors, strict=True))
    assert by_voxel[(0, 0)] == ("a", "t") and by_voxel[(3, 0)] == ("a", "t", "l")
    assert by_voxel[(1, 1)] == ("a",) and by_voxel[(3, 1)] == ("a", "l")
    assert by_voxel[(0, 2)] == ("a", "v") and by_voxel[(3, 2)] == ("a", "v", "l")
    assert r.voxels[:2] == ((0, 0), (3, 0))  # grid order: bottom row first
    worm = preset_robot("worm", "low")
    assert [s for s in worm.sensors] == [(), (), ("a",), ("a",), ("a",), (), ()]


def test_grid_strings_and_custom_task():
    g = parse_shape("1111/1111/1001")
    assert g.shape == (3, 4) and g[0].tolist() == [True, False, False, True]
    task = make_task("vsr", shape="111/101", sensors="avl - a / at - at")
    assert task.sizes == (1 + 2 + 3 + 1 + 2 + 2, 11, 5)
    for shape, sensors in (
        ("1x1", "a a a"),
        ("101", "a - a"),
        ("11", "a a a"),
        ("11", "a q"),
        ("10", "a a"),
    ):
        with pytest.raises(WnchlError):
            make_robot(shape, sensors)
    with pytest.raises(WnchlError):
        make_task("vsr-worm-high", terrain="bumpy")
    with pytest.raises(WnchlError):
        make_task("vsr-worm-high", colour="red")


def test_spring_geometry():
    lo, rest, hi = spring_ranges()
    assert len(rest) == 18
    assert np.all(lo < rest) and np.all(rest < hi)
    # Side springs span the 0.6 m gap; diagonals join opposite mass centres.
    assert rest[0] == pytest.approx(SIDE - 2.4)
    assert rest[-1] == pytest.approx(math.sqrt(2) * (SIDE - 1.2))
    side_min = SIDE * math.sqrt(0.775)
    assert lo[0] == pytest.approx(side_min - 2.4)
    groups = [g for g, *_ in spring_anchors(SIDE)]
    assert [groups.count(g) for g in range(4)] == [4, 4, 8, 2]
    m = spring_effective_masses()
    assert m[-1] == pytest.approx(0.18)  # centre anchors: no rotational term
    assert np.all(m > 0) and np.all(m <= 0.18)


def _single_voxel_area(f, steps=240):
    env = VSREnv(make_robot("1", "a"), terrain="flat")
    env.reset(seed=0)
    ars = []
    for _ in range(steps):
        env.step(np.array([f]))
        ars.append(env.sensors.area_ratio[0])
    return np.array(ars)


def test_voxel_area_at_rest_and_at_full_actuation():
    rest = _single_voxel_area(0.0)
    assert np.all(np.abs(rest[-60:] - 1.0) < 0.01)
    contracted = _single_voxel_area(1.0)
    assert abs(contracted[-60:].mean() - 0.775) < 0.01
    expanded = _single_voxel_area(-1.0)
    assert abs(expanded[-60:].mean() - 1.225) < 0.01


def _random_run(name, terrain, steps, seed):
    task = make_task(name, terrain=terrain)
    env = task.make_env(seed)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi, worst = 1.0, 0.0, math.inf
    for k in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_size))
        assert np.all(np.isfinite(obs)) and not term
        lo, hi = min(lo, obs.min()), max(hi, obs.max())
        if k % 10 == 0:
            worst = min(worst, env.ground_clearance())
    return lo, hi, worst, env


@pytest.mark.parametrize("name", ["vsr-biped-high", "vsr-worm-high"])
def test_sensor_ranges_and_no_tunnelling(name):
    lo, hi, worst, env = _random_run(name, "train", 600, seed=3)
    assert 0.0 <= lo and hi <= 1.0
    # Contacts may overlap a little; a tunnelled body would be metres below.
    assert worst > -0.25
    f = env.sensors.features
    assert np.all((f >= 0) & (f <= 1))


def test_touch_and_lidar_respond():
    env = make_task("vsr-worm-high", terrain="flat").make_env(0)
    obs, _ = env.reset(seed=0)
    assert obs[1] == 0.0  # airborne at the start
    for _ in range(120):
        obs, *_ = env.step(np.zeros(7))
    assert obs[1] == 1.0  # resting on the ground for > 0.25 s
    # The head's 3 rays: -30° hits the flat floor at (centre height)/sin 30°, 0°/+30° miss.
    centre_y = env.sensors.centres[-1, 1]
    assert obs[-3] == pytest.approx((centre_y - 5.0) / math.sin(math.radians(30)) / 10, abs=0.01)
    assert obs[-2] == 1.0 and obs[-1] == 1.0


def test_determinism_and_reuse():
    task = make_task("vsr-biped-high")
    pol = wnchl.make_policy(
        "nchl", task.sizes, np.random.default_rng(0).normal(0, 0.3, (sum(task.sizes), 5)), eta=0.1
    )
    env = task.make_env(0)
    a = rollout(pol, task, seed=11, env=env, max_steps=300)
    rollout(pol, task, seed=12, env=env, max_steps=200)
    b = rollout(pol, task, seed=11, env=env, max_steps=300)
    c = rollout(pol, task, seed=11, max_steps=300)
    assert a == b == c


def test_fast_spring_writes_match_pymunk_setters():
    task = make_task("vsr-worm-medium", terrain="hilly-3-30-1")
    env = task.make_env(0)
    env.reset(seed=0)
    assert env._writer.fast
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1.2, 1.2, (150, 7))
    runs = []
    for fast in (True, False):
        env.fast_springs = fast
        env.reset(seed=0)
        assert env._writer.fast == fast
        runs.append(np.array([env.step(a)[0] for a in acts]))
        lengths = [s.rest_length for s in env.built.springs]
        f = np.clip(acts[-1][env.built.spring_voxel], -1, 1)
        lo, rest, hi = (np.tile(r, 7) for r in spring_ranges())
        want = np.where(f >= 0, rest - (rest - lo) * f, rest + (hi - rest) * -f)
        assert np.array_equal(lengths, want)
        assert np.array_equal([s.stiffness for s in env.built.springs], env._fields[1])
        assert np.array_equal([s.damping for s in env.built.springs], env._fields[2])
    assert np.array_equal(runs[0], runs[1])


def test_terrain_modes():
    env = make_task("vsr-worm-low").make_env(0)
    seen = set()
    for s in range(6):
        _, info = env.reset(seed=s)
        assert info["terrain"] == f"hilly-3-30-{train_terrain_seed(s)}"
        seen.add(info["terrain"])
    assert len(seen) == 6 and not seen & {f"hilly-3-30-{i}" for i in range(5)}
    val = make_task("vsr-worm-low", terrain="validation").make_env(0)
    assert val.reset(seed=7)[1]["terrain"] == "hilly-3-30-2"
    assert env.reset(seed=0, options={"terrain": "flat"})[1]["terrain"] == "flat"


def test_placement():
    env = make_task("vsr-biped-low", terrain="hilly-3-30-4").make_env(0)
    env.reset(seed=0)
    assert env.sensors.corners[..., 0].min() == pytest.approx(11.0, abs=0.01)
    # Java's rule: the lowest voxel 1 m above the ground at its centre (so a vertex of a
    # foot over a rise starts a little nearer; see test_vsr_mechanics for the rule).
    assert 0.85 < env.ground_clearance() <= 1.0


def test_fitness_is_displacement():
    task = make_task("vsr-worm-high", terrain="flat", episode_steps=120)
    fit, res = rollout(_phasesin(task), task, seed=0, record=True)
    assert res.steps == 120 and res.truncated
    # Rewards are per-step displacements after the first period: they sum to nearly all of it.
    assert fit == pytest.approx(res.trajectory.rewards.sum(), abs=0.05)
    assert res.extras["velocity"] == pytest.approx(fit / (121 / 60))


def _phasesin(task):
    from wnchl.tasks.vsr import make_baseline

    return make_baseline("phasesin:f=1,phi=0.5", task)


def test_biped_legs_collide():
    env = VSREnv(preset_robot("biped", "low"), terrain="flat")
    env.reset(seed=0)
    space = env.space
    space.gravity = (0, 0)
    built = env.built
    left = set(built.corner_shapes[0])  # voxel (0, 0): the left foot
    right = set(built.corner_shapes[1])  # voxel (3, 0): the right foot
    hits = []

    def begin(arb, sp, data):
        a, b = arb.shapes
        if (a in left and b in right) or (a in right and b in left):
            hits.append(arb.contact_point_set.points[0].distance)

    space.on_collision(ROBOT_COLLISION, ROBOT_COLLISION, begin=begin)
    # Crafted pose: teleport the right foot's bottom-left body so that its corner
    # square overlaps the left foot's bottom-right square by 0.1 m.
    lf_br = built.bodies[built.corner_body[0, 1]]
    rf_bl = built.bodies[built.corner_body[1, 0]]
    overlap0 = 0.1
    rf_bl.position = (lf_br.position.x - 1.2 + overlap0, lf_br.position.y)
    space.reindex_shapes_for_body(rf_bl)
    env.step(np.zeros(10))
    assert hits, "the two legs never touched"

    def overlap():
        xl = max(lf_br.local_to_world(p).x for p in built.corner_shapes[0][1].get_vertices())
        xr = min(rf_bl.local_to_world(p).x for p in built.corner_shapes[1][0].get_vertices())
        return xl - xr

    # The contact pushes them apart: they collide rather than pass through each other.
    for _ in range(10):
        env.step(np.zeros(10))
    assert overlap() < overlap0 / 2


def test_unstable_physics_ends_the_episode():
    env = make_task("vsr-worm-low", terrain="flat").make_env(0)
    env.reset(seed=0)
    env.built.bodies[0].velocity = (math.nan, 0.0)
    obs, r, term, trunc, info = env.step(np.zeros(7))
    assert term and info["unstable"] and np.all(np.isfinite(obs))
    assert vsr_env.SUBSTEPS >= 1
