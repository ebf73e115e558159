"""VSR mechanics as the Java simulator's: soft springs, sensor windows, placement, friction."""

import math

import numpy as np
import pymunk
import pytest
from dyn4j_voxel import Dyn4jVoxel

from wnchl.tasks import make_task
from wnchl.tasks.vsr.env import DT, ITERATIONS, PLACE_X, SUBSTEPS, VSREnv
from wnchl.tasks.vsr.robot import make_robot
from wnchl.tasks.vsr.sensors import window_lengths
from wnchl.tasks.vsr.springs import SoftSprings, SpringFieldWriter
from wnchl.tasks.vsr.voxel import SIDE, spring_ranges

F, ZETA = 8.0, 0.3
W = 2 * math.pi * F


def _pair(mass: float, dist: float) -> tuple[pymunk.Space, pymunk.Body, pymunk.Body, SoftSprings]:
    """Two free bodies on the x axis joined by one spring at their centres; no gravity."""
    space = pymunk.Space()
    space.iterations = ITERATIONS
    bodies = [pymunk.Body(mass, 1.0), pymunk.Body(mass, 1.0)]
    bodies[1].position = (dist, 0.0)
    spring = pymunk.DampedSpring(bodies[0], bodies[1], (0, 0), (0, 0), dist, 1.0, 0.0)
    space.add(*bodies, spring)
    # dyn4j's joint sees two bare masses of 0.36 kg; our bodies weigh ``mass``.
    soft = SoftSprings(
        np.array([[0], [1]]),
        np.zeros((2, 1), complex),
        np.zeros((2, 1), complex),
        np.zeros(2, complex),
        np.full(2, 1.0 / mass),
        np.ones(2),
        0.36,
        0.0864,
        F,
        ZETA,
        DT,
    )
    soft.bind(np.arange(2))
    return space, bodies, spring, soft


def _dyn4j(mass, rest, steps, u0):
    """dyn4j's soft-constraint step for the pair, iterated (the naive reference).

    k and c from the bare joint's effective mass m = 0.18 kg; the pair's own
    reduced mass M = mass / 2 moves: v' = v - h (k (u - L + h v') + c v') / M.
    """
    m, big_m, h = 0.18, mass / 2, DT
    k, c = m * W * W, 2 * m * ZETA * W
    u, v, out = u0, 0.0, []
    for n in range(steps):
        v = (v - h * k * (u - rest[n]) / big_m) / (1 + h * (c + h * k) / big_m)
        u = u + h * v
        out.append(u)
    return np.array(out)


def _gain(mass, f):
    """Closed form: steady-state amplitude gain of that recurrence at drive frequency f."""
    m, big_m, h = 0.18, mass / 2, DT
    k, c = m * W * W, 2 * m * ZETA * W
    d = 1 + h * (c + h * k) / big_m
    z = np.exp(1j * 2 * math.pi * f * h)
    return abs(h * h * k * z / (big_m * (z - 1) * (z * d - 1) + h * h * k * z))


@pytest.mark.parametrize("mass", [0.36, 0.72, 1.44])
def test_soft_spring_follows_dyn4j_step(mass):
    # Free response from a stretched spring, then a 2 Hz drive of the rest length.
    steps = 600
    t = np.arange(1, steps + 1) * DT
    rest = 0.6 + np.where(t > 2.0, 0.1 * np.sin(2 * math.pi * 2.0 * t), 0.0)
    # Start: bodies 0.8 apart with rest 0.6.
    ours = _drive_from(mass, 0.8, rest, steps)
    ref = _dyn4j(mass, rest, steps, 0.8)
    assert np.max(np.abs(ours - ref)) < 1e-9
    # Steady state of the drive: the closed-form gain of dyn4j's scheme.
    ph = 2 * math.pi * 2.0 * t[-180:]  # 6 whole periods
    basis = np.stack([np.sin(ph), np.cos(ph), np.ones_like(ph)], axis=1)
    coef = np.linalg.lstsq(basis, ours[-180:], rcond=None)[0]
    amp = math.hypot(coef[0], coef[1])
    assert amp / 0.1 == pytest.approx(_gain(mass, 2.0), rel=2e-3)


def _drive_from(mass, u0, rest, steps):
    """pymunk run with rest lengths per step and SoftSprings' parameters; y = X + h V per step."""
    space, bodies, spring, soft = _pair(mass, u0)
    writer = SpringFieldWriter([spring])
    fields = np.zeros((3, 1))
    out = []
    for n in range(steps):
        angle = np.array([b.angle for b in bodies])
        origin = np.array([complex(*b.position) for b in bodies])
        soft.parameters(np.exp(1j * angle), origin, fields[1:])
        fields[0, 0] = rest[n]
        writer.write(fields)
        space.step(DT)
        x = bodies[1].position.x - bodies[0].position.x
        v = bodies[1].velocity.x - bodies[0].velocity.x
        out.append(x + DT * v)
    return np.array(out)


def test_soft_spring_gain_is_below_the_exact_one():
    # Backward Euler at h = 1/60 damps: the discrete gain at 2 Hz is below the
    # continuous one for the same k, c, M (the reason the old explicit springs
    # at 1/180 s made the biped's 2 Hz gaits too lively).
    mass = 0.72
    big_m, m = mass / 2, 0.18
    wn = math.sqrt(m * W * W / big_m)
    zeta = 2 * m * ZETA * W / (2 * big_m * wn)
    r = 2 * math.pi * 2.0 / wn
    exact = 1 / math.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
    assert _gain(mass, 2.0) < exact - 0.01


def _java_counts(interval, steps, dt=1.0 / 60.0):
    """Java's AggregatorSensor, literally: a time-keyed map, oldest dropped while < t - interval."""
    readings: dict[float, int] = {}
    t, out = 0.0, []
    for k in range(steps):
        t = t + dt
        readings[t] = k
        while min(readings) < t - interval:
            del readings[min(readings)]
        out.append(len(readings))
    return out


def test_window_lengths_are_javas():
    for interval, full in ((0.25, 16), (0.5, 31)):
        want = _java_counts(interval, 3600)
        got = window_lengths(interval, 3600).tolist()
        assert got == want
        assert set(got[60:]) == {full - 1, full}  # they alternate
    short = np.array(window_lengths(0.25, 3600)[16:])
    assert 400 < np.sum(short == 15) < 700


def test_velocity_sensor_averages_javas_windows():
    task = make_task("vsr-worm-medium", terrain="flat")
    env = task.make_env(0)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(1)
    s = env.sensors
    n = env.robot.n_voxels
    counts = _java_counts(0.5, 200)
    # obs layout for worm-medium: per voxel a, t, vx, vy (all voxels in the bottom = top row).
    readings = []

    def reading():
        vals = []
        for i, shapes in enumerate(env.built.corner_shapes):
            vel = 0j
            for shape in shapes:
                c = shape.body.local_to_world(shape.center_of_gravity)
                vw = shape.body.velocity_at_world_point(c)
                vel += complex(vw.x, vw.y) / 4
            corners = s.corners[i]
            e1 = complex(*(corners[1] - corners[0]))
            e2 = complex(*(corners[2] - corners[3]))
            u = e1 / abs(e1) + e2 / abs(e2)
            u /= abs(u)
            vals.append(vel * u.conjugate())
        return np.array(vals)

    readings.append(reading())
    for k in range(1, 200):
        obs, *_ = env.step(rng.uniform(-1, 1, n))
        readings.append(reading())
        lv = counts[k]
        assert s.window_counts[1] == lv
        mean = np.mean(readings[-lv:], axis=0)
        want = 0.5 + 0.5 * np.tanh(np.stack([mean.real, mean.imag], axis=1).ravel() / 4)
        got = obs.reshape(n, 4)[:, 2:].ravel()
        assert np.allclose(got, want, atol=1e-9)


def test_settings_as_dyn4j():
    assert (SUBSTEPS, ITERATIONS) == (1, 10)
    env = make_task("vsr-worm-low", terrain="flat").make_env(0)
    env.reset(seed=0)
    sp = env.space
    # dyn4j: v *= 1 - h·0.1 per step.
    assert sp.damping**DT == pytest.approx(1 - DT * 0.1, rel=1e-12)
    robot = env.built.corner_shapes[0][0]
    ground = next(s for s in sp.shapes if s.body is sp.static_body)
    assert robot.friction * ground.friction == pytest.approx(math.sqrt(10 * 0.2))
    assert robot.friction**2 == pytest.approx(10.0)
    assert robot.elasticity * ground.elasticity == pytest.approx(0.1)


def test_placement_by_voxel_centres():
    # hilly-3-30-0: the ground under each voxel's centre, not the highest ground under it.
    env = make_task("vsr-biped-low", terrain="hilly-3-30-0").make_env(0)
    obs, _ = env.reset(seed=0)
    ter = env.terrain
    vox = env.robot.voxels
    centres = np.array([PLACE_X + (x + 0.5) * SIDE for x, _ in vox])
    base = env.built.bodies[0].position.y  # bottom-left lattice vertex, 1/60 s into the fall
    gaps = base + np.array([y * SIDE for _, y in vox]) - ter.height_at(centres)
    assert gaps.min() == pytest.approx(1.0, abs=0.01)
    # The old rule (highest ground under each column) would have started higher here.
    xs = np.linspace(PLACE_X, PLACE_X + 3 * SIDE, 200)
    assert base - ter.height_at(xs).max() < 0.99


def _ranges_java_order():
    """(min, rest, max) per spring in dyn4j's joint order (internal, external, cross, central)."""
    lo, rest, hi = spring_ranges()
    group = [0] * 8 + [8] * 8 + [16] * 2  # our indices of a side, a cross and a central spring
    return lo[group], rest[group], hi[group]


@pytest.mark.parametrize("freq", [1.0, 3.0])
def test_free_voxel_moves_as_dyn4j_solves_it(freq):
    # One voxel, no gravity, driven by a sine: its area ratio step by step against a
    # literal dyn4j step (10 Gauss-Seidel iterations over the 18 soft joints).
    env = VSREnv(make_robot("1", "a"), terrain="flat")
    env.reset(seed=0)
    env.space.gravity = (0.0, 0.0)
    for b in env.built.bodies:
        b.velocity, b.angular_velocity = (0.0, 0.0), 0.0
    ref = Dyn4jVoxel()
    lo, rest, hi = _ranges_java_order()
    ours, theirs = [], []
    for k in range(1, 241):
        f = math.sin(2 * math.pi * freq * k * DT)
        env.step(np.array([f]))
        ours.append(env.sensors.area_ratio[0])
        ref.step(list(np.where(f >= 0, rest - (rest - lo) * f, rest + (hi - rest) * -f)))
        theirs.append(ref.area() / SIDE**2)
    ours, theirs = np.array(ours), np.array(theirs)
    assert np.ptp(theirs[-60:]) > 0.3  # it does move
    assert np.max(np.abs(ours - theirs)) < 1e-3


def _cross(a: complex, b: complex) -> float:
    return a.real * b.imag - a.imag * b.real


def test_spring_parameters_against_a_per_spring_loop():
    env = make_task("vsr-biped-high", terrain="hilly-3-30-0").make_env(0)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(120):
        obs, *_ = env.step(rng.uniform(-1, 1, 10))
    s, soft, built = env.sensors, env.built.soft, env.built
    got = np.zeros((2, soft.n))
    soft.parameters(s.corner_rot, s.corner_origin, got)
    rows = s.body_corner_row
    rot, origin = s.corner_rot[rows], s.corner_origin[rows]
    w, h = 2 * math.pi * F, DT
    voxel_of = np.repeat(np.arange(len(built.corner_shapes)), 18)
    for j, spring in enumerate(built.springs):
        ends = soft.ends[:, j]
        anchors = (complex(*spring.anchor_a), complex(*spring.anchor_b))
        world = [origin[b] + rot[b] * a for b, a in zip(ends, anchors, strict=True)]
        n = (world[1] - world[0]) / abs(world[1] - world[0])
        inv_ours = inv_bare = 0.0
        for body_i, body, a in zip(ends, (spring.a, spring.b), anchors, strict=True):
            cog = complex(*body.center_of_gravity)
            inv_ours += 1 / body.mass + _cross(rot[body_i] * (a - cog), n) ** 2 / body.moment
            # dyn4j's body: the corner square the anchor belongs to (nearest square centre).
            squares = [
                complex(*built.corner_centre[voxel_of[j], c])
                for c in range(4)
                if built.corner_body[voxel_of[j], c] == body_i
            ]
            centre = min(squares, key=lambda q: abs(q - a))
            inv_bare += 1 / 0.36 + _cross(rot[body_i] * (a - centre), n) ** 2 / 0.0864
        k = w * w / inv_bare
        c = 2 * ZETA * w / inv_bare
        damping = math.log1p(h * (c + h * k) * inv_ours) / (h * inv_ours)
        assert got[0, j] == pytest.approx(k, rel=1e-9)
        assert got[1, j] == pytest.approx(damping, rel=1e-9)
