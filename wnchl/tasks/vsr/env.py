"""VSREnv: a voxel-based soft robot walking on a 2-D terrain, Gymnasium-style.

Order of events, as in the Java simulator's loop (world step, then the robot
senses and acts): ``reset`` places the robot and advances one control period
with no actuation, then senses; each ``step(action)`` sets the rest lengths
from ``action`` (one signal per voxel, clipped to [-1, 1], +1 = contract),
advances one control period and senses again.

The mechanics follow the Java simulator's dyn4j world: one 1/60 s step with 10
solver iterations, springs as dyn4j's soft distance joints (``springs.py``),
dyn4j's damping, friction and placement. Settings are fixed: fitness values are
only comparable under one setting, since the gaits are chaotic in them.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pymunk
from gymnasium import spaces
from gymnasium.utils import seeding
from pymunk._chipmunk_cffi import lib as _cp

from wnchl.errors import WnchlError
from wnchl.tasks.vsr import ccd as _ccd
from wnchl.tasks.vsr import kernel
from wnchl.tasks.vsr.robot import RobotSpec
from wnchl.tasks.vsr.sensors import COL_POS, SensorBank
from wnchl.tasks.vsr.springs import SpringFieldWriter
from wnchl.tasks.vsr.terrain import GROUND_DEPTH, Terrain, parse_terrain
from wnchl.tasks.vsr.voxel import (
    DAMPING_PER_S,
    ELASTICITY,
    GROUND_CATEGORY,
    GROUND_COLLISION,
    GROUND_FRICTION,
    ROBOT_COLLISION,
    SIDE,
    BuiltRobot,
    build_robot,
    spring_ranges,
)

DT = 1.0 / 60.0  # control period (s)
EPISODE_STEPS = 3600  # 60 s
SUBSTEPS = 1  # physics steps per control period, as dyn4j's world.step(1) at 1/60 s
ITERATIONS = 10  # solver iterations per physics step (dyn4j: 10 velocity + 10 position)
GRAVITY = -9.8  # m/s², dyn4j's default
COLLISION_SLOP = 0.005  # m of overlap allowed: dyn4j's linear tolerance
COLLISION_BIAS = (1.0 - 0.2) ** 60  # overlap left after 1 s: 20 % per step (dyn4j's baumgarte)
CCD = True  # dyn4j's continuous collision detection after each step (ccd.py)
PLACE_X = 11.0  # robot's left edge (m)
PLACE_GAP = 1.0  # initial gap between the robot and the ground (m)
TRAIN = "train"
VALIDATION = "validation"  # hilly-3-30-(seed mod 5): seeds 0-4 are the validation terrains
TRAIN_HILLS = (3.0, 30.0)  # training terrains are hilly-3-30-<derived seed>
_TRAIN_TAG = 0x565352  # "VSR": separates the terrain stream from other uses of a seed


def train_terrain_seed(episode_seed: int) -> int:
    """The hilly seed of a training evaluation, derived from the episode seed.

    ``5 + SeedSequence([episode_seed, 0x565352]).generate_state(1)[0] mod (2³¹ − 5)``:
    a fresh, reproducible terrain per evaluation that never equals a validation
    terrain (seeds 0–4).
    """
    state = np.random.SeedSequence([int(episode_seed) & 0xFFFFFFFFFFFFFFFF, _TRAIN_TAG])
    return 5 + int(state.generate_state(1, np.uint64)[0] % np.uint64(2**31 - 5))


class VSREnv(gymnasium.Env):
    """One robot on one terrain, a ``gymnasium.Env`` (the presets are registered as
    ``wnchl/VSR-<shape>-<sensors>-v0``); reuse across episodes with ``reset(seed=...)``.

    Observations: float64 in [0, 1] (``observation_space``); actions: one float64 per
    voxel in [-1, 1] (clipped; +1 = contract).

    Args:
        robot: shape and sensors (see :mod:`wnchl.tasks.vsr.robot`).
        terrain: ``"train"`` (a fresh ``hilly-3-30-S`` per episode, S derived from
            the episode seed by :func:`train_terrain_seed`), ``"validation"``
            (``hilly-3-30-(seed mod 5)``), ``"flat"`` or
            ``"hilly-H-W-SEED"``. ``reset(options={"terrain": ...})`` overrides it
            for one episode.
        seed: seeds ``np_random``, which draws the episode seed when ``reset`` gets
            ``seed=None``.
        episode_steps: control steps before ``truncated`` (3600 = 60 s).
        render_mode: None or ``"rgb_array"`` (:meth:`render`).
    """

    metadata = {"dt": DT, "render_modes": ["rgb_array"], "render_fps": round(1.0 / DT)}
    physics_step = DT / SUBSTEPS  # s per chipmunk step
    substeps = SUBSTEPS
    fast_springs = True  # False: set spring fields through pymunk (reference path, tests)
    use_kernel = True  # False: the numpy reference instead of the compiled kernel (tests)

    def __init__(
        self,
        robot: RobotSpec,
        terrain: str = TRAIN,
        seed: int | None = None,
        episode_steps: int = EPISODE_STEPS,
        render_mode: str | None = None,
    ) -> None:
        if terrain not in (TRAIN, VALIDATION):
            parse_terrain(terrain)  # fail early on a bad name
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise WnchlError(
                f"VSREnv: render_mode must be None or 'rgb_array', got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0.0, 1.0, (robot.n_inputs,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (robot.n_voxels,), np.float64)
        self.robot = robot
        self.terrain_name = terrain
        self.episode_steps = int(episode_steps)
        self.observation_size = robot.n_inputs
        self.action_size = robot.n_voxels
        self._inv_n = 1.0 / robot.n_voxels
        self.sensors = SensorBank(robot, DT)
        # (voxels, 18) tables: row i holds voxel i's springs (the springs' voxel-major order).
        lo, rest, hi = spring_ranges()
        self._rest = np.tile(rest, (robot.n_voxels, 1))
        self._span = np.stack([rest - lo, hi - rest])  # (2, 18): per f⁺ and per f⁻
        self._pm = np.zeros((robot.n_voxels, 2))
        if seed is not None:  # the same stream as default_rng(seed)
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._terrain_cache: dict[str, Terrain] = {}
        self.space: pymunk.Space | None = None
        self.built: BuiltRobot | None = None
        self.terrain: Terrain | None = None
        self._steps = 0
        self._x0 = self._x = 0.0
        self.action = np.zeros(robot.n_voxels)

    # -- world building ------------------------------------------------------
    def _terrain_for(self, name: str, seed: int) -> Terrain:
        h, w = TRAIN_HILLS
        if name == TRAIN:
            name = f"hilly-{int(h)}-{int(w)}-{train_terrain_seed(seed)}"
        elif name == VALIDATION:
            name = f"hilly-{int(h)}-{int(w)}-{seed % 5}"
        t = self._terrain_cache.get(name)
        if t is None:
            t = parse_terrain(name)
            if len(self._terrain_cache) > 64:
                self._terrain_cache.clear()
            self._terrain_cache[name] = t
        return t

    def _build(self, terrain: Terrain) -> BuiltRobot:
        # A fresh space each episode: chipmunk keeps warm-start impulses and contact
        # caches in its objects, so reusing them would make episodes depend on history.
        space = pymunk.Space()
        space.gravity = (0.0, GRAVITY)
        space.iterations = ITERATIONS
        # dyn4j scales velocities by (1 - h·d) each step; pymunk by damping**h.
        space.damping = (1.0 - DT / SUBSTEPS * DAMPING_PER_S) ** (SUBSTEPS / DT)
        space.collision_slop = COLLISION_SLOP
        space.collision_bias = COLLISION_BIAS
        ground_filter = pymunk.ShapeFilter(categories=GROUND_CATEGORY)
        bottom = terrain.bottom
        xs, ys = terrain.xs.tolist(), terrain.ys.tolist()
        quads = []
        for i in range(len(xs) - 1):
            quad = pymunk.Poly(
                space.static_body,
                [(xs[i], ys[i]), (xs[i], bottom), (xs[i + 1], bottom), (xs[i + 1], ys[i + 1])],
            )
            quad.friction = GROUND_FRICTION
            quad.elasticity = ELASTICITY
            quad.filter = ground_filter
            quad.collision_type = GROUND_COLLISION
            quads.append(quad)
        space.add(*quads)
        built = build_robot(space, self.robot, self._placement(terrain), DT / SUBSTEPS)
        self.sensors.attach(space, built)
        self._ccd: _ccd.RobotCCD | None = None
        if CCD:
            self._ccd = _ccd.RobotCCD(
                _ccd.ground_quads(xs, ys, GROUND_DEPTH),
                built.corner_body.tolist(),
                built.corner_centre.tolist(),
                [tuple(b.center_of_gravity) for b in built.bodies],
                [b.mass for b in built.bodies],
                [b.moment for b in built.bodies],
                DT,
                use_kernel=self.use_kernel,
            )
            # Keyed by the shapes the collision callbacks see (arbiter.shapes).
            self._quad_index: dict[pymunk.Shape, int] = {q: k for k, q in enumerate(quads)}
            self._square_index: dict[pymunk.Shape, int] = {
                built.corner_shapes[i][c]: 4 * i + k
                for i in range(len(built.corner_shapes))
                for k, c in enumerate(_ccd.JAVA_CORNERS)
            }
        self._quads = quads
        self.space, self.built, self.terrain = space, built, terrain
        self._writer = SpringFieldWriter(built.springs, fast=self.fast_springs)
        self._soft = built.soft
        self._soft.bind(self.sensors.body_corner_row)
        # Rows: rest length, stiffness, damping per spring (voxel-major).
        self._fields = np.zeros((3, len(built.springs)))
        self._rest_rows = self._fields[0].reshape(self.robot.n_voxels, -1)
        self._rest_rows[:] = self._rest
        space.step(0.0)  # pymunk's own first-step checks (masses, moments); advances nothing
        # The compiled per-step kernel (same bits as the numpy reference), when there is one.
        self._kernel: kernel.StepKernel | None = None
        kern = kernel.load() if self.use_kernel and self._writer.fast else None
        if kern is not None and kernel.layout_ok():
            self._kernel = kernel.StepKernel(kern, self)
        # The compiled step counts the ground contacts in C callbacks when it can.
        if self._kernel is None or not self._kernel.arm(space, ROBOT_COLLISION, GROUND_COLLISION):
            space.on_collision(
                ROBOT_COLLISION,
                GROUND_COLLISION,
                begin=self._on_begin,
                separate=self._on_separate,
            )
        self.sensors.kernel = self._kernel
        self.ccd_events = 0
        return built

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.sensors.on_begin(arbiter, space, data)
        if self._ccd is not None:
            a, b = arbiter.shapes
            sq = self._square_index.get(a, self._square_index.get(b))
            q = self._quad_index.get(b, self._quad_index.get(a))
            if sq is not None and q is not None:
                self._ccd.contact(sq, q, 1)

    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.sensors.on_separate(arbiter, space, data)
        if self._ccd is not None:
            a, b = arbiter.shapes
            sq = self._square_index.get(a, self._square_index.get(b))
            q = self._quad_index.get(b, self._quad_index.get(a))
            if sq is not None and q is not None:
                self._ccd.contact(sq, q, -1)

    def _toi(self, ccd: _ccd.RobotCCD) -> bool:
        """dyn4j's TOI pass on the state just predicted; True if it moved a body."""
        rows = self.sensors._cs
        events = ccd.events(rows if ccd._kernel is not None else rows.tolist())
        if not events:
            return False
        self.ccd_events += len(events)
        moves: dict[int, list[float]] = {}
        for sq, t1, new in events:
            body, dx, dy, dth = ccd.share(sq, t1, new, rows.tolist())
            m = moves.setdefault(body, [0.0, 0.0, 0.0])
            m[0] += dx
            m[1] += dy
            m[2] += dth
        assert self.built is not None  # stepping: the world is built
        for body, (dx, dy, dth) in moves.items():
            b = self.built.bodies[body]
            b.angle = b.angle + dth  # about the centre of gravity
            px, py = b.position
            b.position = (px + dx, py + dy)
        return True

    def _placement(self, terrain: Terrain) -> tuple[float, float]:
        """Bottom-left corner: left edge at x = 11 m, lowest voxel 1 m above the ground.

        As Java's Locomotion: the gap of a voxel is its bottom minus the ground height
        at its centre's x (not the highest ground under it).
        """
        x0 = PLACE_X
        xs = np.array([x0 + (x + 0.5) * SIDE for x, _ in self.robot.voxels])
        bottoms = np.array([y * SIDE for _, y in self.robot.voxels])
        gap = float(np.min(bottoms - terrain.height_at(xs)))
        return x0, PLACE_GAP - gap

    # -- Env protocol --------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Build the world for this episode; returns the first observation (t = 1/60 s).

        ``seed`` picks the terrain of a ``train`` / ``validation`` env and re-seeds
        ``np_random`` (``super().reset``); without it the episode seed is drawn from
        ``np_random``.
        """
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        name = (options or {}).get("terrain", self.terrain_name)
        terrain = self._terrain_for(str(name), int(seed))
        built = self._build(terrain)
        self._steps = 0
        self.action = np.zeros(self.robot.n_voxels)
        self._x0 = float(self.sensors.read_state()[:, COL_POS][built.corner_body].mean())
        if self._kernel is not None:
            obs = self._kernel_step(self.action, first=True)
        else:
            self.sensors.predict()
            self._update_springs()
            self._advance()
            obs = self._after_step()
        self._x = self.sensors.x_sum() * self._inv_n
        return obs, self._info(terrain=terrain.name)

    def _update_springs(self) -> None:
        """dyn4j's stiffness and damping for the current geometry, written with the rest lengths."""
        s = self.sensors
        self._soft.parameters(s.corner_rot, s.corner_origin, self._fields[1:])
        self._writer.write(self._fields)

    def _after_step(self) -> np.ndarray:
        """dyn4j's continuous collision pass, then sense (with the kernel: and the springs)."""
        s = self.sensors
        s.predict()
        ccd = self._ccd
        if ccd is not None and self._toi(ccd):
            s.predict()
        return s.sense(predicted=True)

    def _advance(self) -> None:
        h = DT / SUBSTEPS
        assert self.space is not None  # reset built it (step checks)
        space = self.space._space
        step = _cp.cpSpaceStep
        # pymunk's Space.step only adds deferred add/remove and post-step work around
        # this call; we use none of them, so call chipmunk directly.
        for _ in range(SUBSTEPS):
            step(space, h)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply one signal per voxel (grid order), advance 1/60 s, sense.

        Reward = this step's x displacement of the robot's centre (m); the episode
        is ``terminated`` only if the physics blows up (non-finite state).
        """
        if self.space is None:
            raise WnchlError("VSREnv.step called before reset")
        a = action
        if type(a) is not np.ndarray or a.dtype != np.float64 or a.ndim != 1:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape[0] != self.action_size:
            raise WnchlError(
                f"VSR action has {a.shape[0]} values, the robot has {self.action_size} voxels"
            )
        x_before = self._x
        if self._kernel is not None:  # the whole step in one C call (same bits)
            obs = self._kernel_step(a, first=False)
        else:
            self._reference_step(a)
            obs = self._after_step()
        self._steps += 1
        x = self.sensors.x_sum() * self._inv_n
        if not math.isfinite(x):  # the physics blew up: end the episode, keep the last x
            obs = np.nan_to_num(obs, nan=0.5, posinf=1.0, neginf=0.0)
            return obs, 0.0, True, False, self._info(unstable=True)
        self._x = x
        info = {"x": x, "x0": self._x0, "t": (self._steps + 1) * DT, "steps": self._steps}
        return obs, x - x_before, False, self._steps >= self.episode_steps, info

    def _kernel_step(self, a: np.ndarray, first: bool) -> np.ndarray:
        """The compiled step (``vsr_step``): clip, rest lengths, physics, CCD, sensing."""
        kern = self._kernel
        assert kern is not None
        kern.act_in[:] = a
        self.sensors._xsum = kern.step(self.sensors, first)
        self.ccd_events += kern.k.n_events
        self.action = kern.act.copy()
        return kern.obs.copy()

    def _reference_step(self, a: np.ndarray) -> None:
        """The numpy / Python reference of ``vsr_step`` up to the physics step."""
        # Clip first: max/min keep a NaN, which the sum then reveals (nan_to_num before
        # or after clipping gives the same signal: NaN -> 0, ±inf -> ±1).
        a = np.maximum(a, -1.0)
        np.minimum(a, 1.0, out=a)
        if not math.isfinite(np.add.reduce(a)):
            a = np.nan_to_num(a, nan=0.0)
        self.action = a
        # rest − ((rest − min)·f⁺ + (max − rest)·f⁻), f⁺ = max(f, 0), f⁻ = min(f, 0): one
        # term is an exact 0, so this is rest − (rest − min)·f or rest + (max − rest)·(−f).
        fp, fm = np.maximum(a, 0.0)[:, None], np.minimum(a, 0.0)[:, None]
        self._rest_rows[:] = self._rest - (self._span[0] * fp + self._span[1] * fm)
        self._update_springs()
        self._advance()

    def _info(self, **extra: object) -> dict:
        return {
            "x": self._x,
            "x0": self._x0,
            "t": (self._steps + 1) * DT,
            "steps": self._steps,
            **extra,
        }

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the current frame (:func:`wnchl.tasks.vsr.render.draw_frame`),
        (height, width, 3) uint8; None otherwise or before the first reset."""
        if self.render_mode != "rgb_array" or self.space is None:
            return None
        from wnchl.tasks.vsr.render import draw_frame

        return np.asarray(draw_frame(self).convert("RGB"))

    def close(self) -> None:
        self.space = None
        self.built = None

    # -- helpers for tests and the renderer ---------------------------------
    def ground_clearance(self) -> float:
        """Smallest height (m) of any corner-square vertex above the ground under it.

        Negative values are penetration; a body that tunnelled through the ground
        shows up as metres below it. Vertices over the two end walls (x outside the
        profile's second and last-but-one points) are left out: "under" means little
        on a near-vertical wall.
        """
        if self.built is None or self.terrain is None:
            raise WnchlError("VSREnv.ground_clearance called before reset")
        pts: list[tuple[float, ...]] = []
        for shapes in self.built.corner_shapes:
            for shape in shapes:
                body = shape.body
                assert body is not None  # every corner square is on its body
                pts.extend(tuple(body.local_to_world(v)) for v in shape.get_vertices())
        p = np.array(pts)
        xs = self.terrain.xs
        p = p[(p[:, 0] >= xs[1]) & (p[:, 0] <= xs[-2])]
        if len(p) == 0:
            return math.inf
        return float((p[:, 1] - self.terrain.height_at(p[:, 0])).min())
