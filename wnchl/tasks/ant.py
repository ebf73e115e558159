"""The paper's Ant task: ``AntBulletEnv-v0`` rebuilt directly on ``pybullet`` (no ``gym``).

:class:`AntEnv` reproduces ``pybullet_envs.gym_locomotion_envs.AntBulletEnv`` of
pybullet 3.2.7 (physics settings, 28-value observation, 8 torques ``250·a``,
reward terms, termination) behind a Gymnasium-style interface, headless
(``pybullet.DIRECT``). One physics world per env, built once and reused across
episodes with ``saveState``/``restoreState``; ``reset(options={"qpos": q})``
starts from 8 given joint angles (zero velocity) for replays and comparisons.

:class:`AntEnv` is a ``gymnasium.Env`` (observation and action ``Box`` spaces, ``np_random``
seeded through ``super().reset(seed=...)``, ``render_mode="rgb_array"``): importing
wnchl registers it as ``wnchl/AntBulletEnv-v0``; its observations are the same bits
either way.

The tasks ``ant-medium`` (28-128-64-8) and ``ant-high`` (28-256-128-8) evolve η
(Table 1 of the paper) and score an episode with :class:`AntFitness`: the sum of
the progress reward term, with the reference code's early stop.

Fidelity check (``tools/check_ant_fidelity.py``, run in a throwaway venv with
``gym`` 0.26.2 and a shim that skips ``pybullet_envs/__init__``'s registry
calls, NumPy 2.4.6, pybullet 3.2.7). For 6 consecutive episodes of one original
env and one :class:`AntEnv`, the original's drawn initial joint angles are
passed to ``reset(options={"qpos": q})`` and both envs receive the same actions
for up to 1000 steps: random in [-1.3, 1.3] (clipping exercised; float64 and
float32 arrays), all zeros and small ones (the ant collapses, terminated at
step 20), bang-bang ±1; three episodes ran the full 1000 steps. Compared per
step: the float32 observation bit for bit, the reward and each of its five
terms, and ``terminated``. Found:

- Episodes 2 and later: observations bitwise identical at every step
  (including the reset observation), rewards and all terms exactly equal,
  termination at the same step.
- Episode 1 of a freshly built original env differs in one known way: its
  reset computes the body x/y mean over the robot's 21 parts only (the floor is
  added to the part list right after the first reset), so ``obs[1]`` (sine of
  the heading error) at reset (by ~3e-7) and the first step's progress differ (seen: by ~0.009,
  against episode fitnesses of tens to hundreds); every later step of that
  episode is bitwise identical again. This env always uses the steady-state
  22-point mean, i.e. it equals the original's episodes 2, 3, ...
- One ``getJointStates``/``getLinkStates``/``getContactPoints`` call per step
  instead of the original's per-joint, per-part and per-foot calls returns
  identical values (as does one ``resetJointStatesMultiDof`` and one
  ``setJointMotorControlArray`` per reset instead of 16 calls), and so do the
  Python-float rewrites of the original's small NumPy expressions (clips, means
  via :func:`pairwise_sum`); the NumPy calls whose bits may depend on the
  BLAS/libm build (``dot``, ``arctan2``, ``sin``, ``cos``) are kept as the
  original makes them.

Speed. ``env.step`` makes its pybullet calls in one C call where it can
(:mod:`wnchl.tasks.ant_kernel`): the torque command, the step, one actual-state request
read for the joints, base and 20 links, and one contact request, through pybullet's C
API; the arithmetic below is the same either way, and so are the bits
(``tests/test_ant_kernel.py``). Through the Python API the same work is seven calls, four
of them the same state request and one building 120 tuples: ~21 µs a step against ~4 µs
(2026-12-25, AVX-512 host, bare physics ~175 µs a step). Before the kernel, in
instructions per step (``python tools/ant_step_cost.py``, valgrind: immune to the load of
a shared machine; ant-medium, one random NcHL genome, 300 steps): bare physics
(``setJointMotorControlArray`` + ``stepSimulation``) 1.83 M; ``env.step`` added 0.51 M
(28 %), of which pybullet's own query calls were 0.27 M (15 %); the rest is the Python
and NumPy arithmetic of the observation, kept as the original does it where bits could
depend on it (``dot``, ``arctan2``, ``sin``, ``cos``).
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import sys
from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from wnchl.errors import WnchlError
from wnchl.limits import MAX_INT, integer
from wnchl.tasks.ant_signals import ACTIONS, OBSERVATIONS
from wnchl.tasks.base import Task, register_task

if TYPE_CHECKING:
    from wnchl.tasks.runner import Controller, ControllerSource

DT = 0.0165  # one env step = one stepSimulation of 4 substeps of 0.0165/4 s
MAX_STEPS = 1000
OBS_SIZE = 28
ACT_SIZE = 8
POWER = 250.0  # robot power 2.5 × joint power_coef 100
TARGET_X, TARGET_Y = 1e3, 0  # the original's walk target (y is the int 0)

# Revolute joints in the MJCF's order (hip_1, ankle_1, ..., ankle_4): the action order.
_REV = (1, 3, 6, 8, 11, 13, 16, 18)
_FEET = (4, 9, 14, 19)  # front_left, front_right, left_back, right_back foot links
_N_LINKS = 20
_LIMIT32 = float(np.float32(0.99))  # the original compares float32 |x| with 0.99 in float32
pb: Any = None  # pybullet, imported by the first AntEnv: registering the tasks stays cheap


def _load_pybullet() -> Any:
    global pb
    if pb is None:
        # pybullet's C module prints a build-time banner to stderr on import; with one
        # import per worker it clutters every training log, so C-level stderr is muted.
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            with open(os.devnull, "wb") as null:
                os.dup2(null.fileno(), 2)
                import pybullet

                ctypes.CDLL(None).fflush(None)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        pb = pybullet
    return pb


def pairwise_sum(xs: list[float]) -> float:
    """NumPy's float64 ``add.reduce`` of a 1-D array (its pairwise summation), for n ≤ 128.

    Summing ~20 floats this way in Python is 3x cheaper than a NumPy call and
    gives the same bits (tested against ``np.add.reduce``), which keeps the
    observation bitwise equal to the original's ``np.mean``.
    """
    n = len(xs)
    if n < 8:
        res = 0.0  # the reduction starts from the identity; -0.0 sums become 0.0 as in NumPy
        for v in xs:
            res += v
        return res
    if n > 128:
        return float(np.add.reduce(np.asarray(xs, dtype=np.float64)))
    r = list(xs[:8])
    stop = n - n % 8
    for i in range(8, stop, 8):
        for k in range(8):
            r[k] += xs[i + k]
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for i in range(stop, n):
        res += xs[i]
    return 0.0 + res


def _sum8(x: list[float]) -> float:
    """``pairwise_sum`` of exactly 8 values, unrolled (the electricity means)."""
    return 0.0 + (((x[0] + x[1]) + (x[2] + x[3])) + ((x[4] + x[5]) + (x[6] + x[7])))


def _sum22(x: list[float]) -> float:
    """``pairwise_sum`` of exactly 22 values, unrolled (the body's x/y mean over 22 parts):
    8 running sums over x[0:16], combined pairwise, then x[16:22] added in turn."""
    res = (((x[0] + x[8]) + (x[1] + x[9])) + ((x[2] + x[10]) + (x[3] + x[11]))) + (
        ((x[4] + x[12]) + (x[5] + x[13])) + ((x[6] + x[14]) + (x[7] + x[15]))
    )
    return 0.0 + (((((res + x[16]) + x[17]) + x[18]) + x[19]) + x[20]) + x[21]


class AntEnv(gymnasium.Env):
    """AntBulletEnv-v0 on one private pybullet world (DIRECT, headless), a ``gymnasium.Env``
    (registered as ``wnchl/AntBulletEnv-v0``, :mod:`wnchl.gym_envs`).

    Args:
        seed: seeds ``np_random``, the generator of initial joint angles (``U(-0.1, 0.1)``);
            ``reset(seed=...)`` re-seeds it (``super().reset``).
        max_steps: episodes are truncated after this many steps (1000 as in gym's registration).
        render_mode: None or ``"rgb_array"`` (:meth:`render`: pybullet's software
            renderer, a camera following the torso).

    Observations are float32 in [-5, 5] (bitwise those of the original); actions are
    8 values, clipped to [-1, 1] (float32 or float64); ``info`` carries the five reward
    terms (``alive``, ``progress``, ``electricity``, ``joints_at_limit``,
    ``feet_collision``) and the body's ``x``, ``y``.
    """

    observation_size = OBS_SIZE
    action_size = ACT_SIZE
    dt = DT
    metadata = {"render_modes": ["rgb_array"], "render_fps": 1.0 / DT}

    def __init__(
        self,
        seed: int | None = None,
        *,
        max_steps: int = MAX_STEPS,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise WnchlError(
                f"AntEnv: render_mode must be None or 'rgb_array', got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._width, self._height = int(width), int(height)
        self.observation_space = spaces.Box(-5.0, 5.0, (OBS_SIZE,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACT_SIZE,), np.float32)
        self.max_steps = int(max_steps)
        if seed is not None:  # the same stream as default_rng(seed)
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._cid = -1
        self._build()
        self._initial_z: float | None = 0.0  # None until the first state after reset
        self._potential = 0.0
        self._stepping = False  # reset() starts an episode; step() before it is a mistake
        self._steps = 0
        self._feet_contact = [0.0] * 4
        self._nan_seen = False
        self._j = np.zeros(2 * ACT_SIZE, dtype=np.float32)
        self._speeds = [0.0] * ACT_SIZE
        self.joints_at_limit = 0

    # -- world -------------------------------------------------------------------------
    def _build(self) -> None:
        """Create the world with the original's call sequence (plane first, then robot)."""
        import pybullet_data

        pb = _load_pybullet()
        cid = pb.connect(pb.DIRECT)
        self._cid = cid
        pb.resetSimulation(physicsClientId=cid)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=cid)
        self._world_settings()
        data = pybullet_data.getDataPath()
        self.floor = pb.loadSDF(os.path.join(data, "plane_stadium.sdf"), physicsClientId=cid)[0]
        pb.changeDynamics(self.floor, -1, lateralFriction=0.8, restitution=0.5, physicsClientId=cid)
        pb.changeVisualShape(self.floor, -1, rgbaColor=[1, 1, 1, 0.8], physicsClientId=cid)
        flags = (
            pb.URDF_USE_SELF_COLLISION
            | pb.URDF_USE_SELF_COLLISION_EXCLUDE_ALL_PARENTS
            | pb.URDF_GOOGLEY_UNDEFINED_COLORS
        )
        self.robot = pb.loadMJCF(
            os.path.join(data, "mjcf", "ant.xml"), flags=flags, physicsClientId=cid
        )[0]
        for j in range(pb.getNumJoints(self.robot, physicsClientId=cid)):
            pb.setJointMotorControl2(
                self.robot,
                j,
                pb.POSITION_CONTROL,
                positionGain=0.1,
                velocityGain=0.1,
                force=0,
                physicsClientId=cid,
            )
        lo = np.empty(ACT_SIZE)
        hi = np.empty(ACT_SIZE)
        for k, j in enumerate(_REV):
            info = pb.getJointInfo(self.robot, j, physicsClientId=cid)
            lo[k], hi[k] = info[8], info[9]
        # Same float operations as Joint.current_relative_position, vectorised.
        self._jmid_l = (0.5 * (lo + hi)).tolist()
        self._jrange_l = (hi - lo).tolist()
        self._rot = np.zeros((3, 3))
        self._rot[2, 2] = 1.0
        self._floor_xyz = tuple(
            pb.getBasePositionAndOrientation(self.floor, physicsClientId=cid)[0]
        )
        self._links = list(range(_N_LINKS))
        self._state_id = pb.saveState(physicsClientId=cid)
        from wnchl.tasks.ant_kernel import StepKernel

        self._kernel = StepKernel.bind(self)  # None: the Python calls (the same values)

    def _world_settings(self) -> None:
        cid = self._cid
        pb.setGravity(0, 0, -9.8, physicsClientId=cid)
        pb.setDefaultContactERP(0.9, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=DT / 4 * 4, numSolverIterations=5, numSubSteps=4, physicsClientId=cid
        )

    @property
    def client(self) -> int:
        """The pybullet physics client id (for rendering and inspection)."""
        return self._cid

    # -- Gymnasium-style API --------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Restore the saved world and set the 8 joint angles (``options["qpos"]`` or random).

        Returns the first observation and an info dict with ``x``, ``y``, ``qpos``.
        """
        if self._cid < 0:
            raise WnchlError("AntEnv is closed")
        super().reset(seed=seed)
        q = None if not options else options.get("qpos")
        if q is None:
            q = self.np_random.uniform(-0.1, 0.1, ACT_SIZE)
        else:
            q = np.asarray(q, dtype=np.float64)
            if q.shape != (ACT_SIZE,) or not np.isfinite(q).all():
                raise WnchlError(f"ant reset: qpos must be 8 finite joint angles, got {q.shape}")
        cid = self._cid
        self._stepping = True
        pb.restoreState(self._state_id, physicsClientId=cid)
        self._world_settings()
        # One call each for the 8 joints (the original makes 16): the same pose and motors.
        pb.resetJointStatesMultiDof(
            self.robot,
            _REV,
            targetValues=[[v] for v in q.tolist()],
            targetVelocities=[[0.0]] * ACT_SIZE,
            physicsClientId=cid,
        )
        pb.setJointMotorControlArray(
            self.robot,
            _REV,
            pb.POSITION_CONTROL,
            targetPositions=[0.0] * ACT_SIZE,
            targetVelocities=[0.0] * ACT_SIZE,
            positionGains=[0.1] * ACT_SIZE,
            velocityGains=[0.1] * ACT_SIZE,
            forces=[0.0] * ACT_SIZE,
            physicsClientId=cid,
        )
        self._feet_contact = [0.0] * 4
        self._initial_z = None
        self._steps = 0
        kernel = self._kernel
        obs, dist, xy = self._calc_state(
            kernel.observe() if kernel is not None else self._read_state()
        )
        self._potential = -dist / DT
        return obs, {"x": xy[0], "y": xy[1], "qpos": q.copy()}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Apply torques ``250·clip(a, -1, 1)``, advance 0.0165 s, observe and score."""
        if not self._stepping:  # also after close(): as VSREnv and Gymnasium's order check
            raise WnchlError(
                "AntEnv is closed" if self._cid < 0 else "AntEnv.step called before reset"
            )
        a = np.asarray(action)
        if a.dtype.kind not in "biuf":
            raise WnchlError(f"ant step: action must be 8 real numbers, got {a.dtype}")
        if a.dtype != np.float32 and a.dtype != np.float64:
            a = a.astype(np.float64)
        if a.shape != (ACT_SIZE,):
            raise WnchlError(f"ant step: action must have shape (8,), got {a.shape}")
        al = a.tolist()  # exact Python floats, float32 or float64 alike
        if not all(map(math.isfinite, al)):
            raise WnchlError("ant step: action contains non-finite values")
        cid = self._cid
        forces = [POWER * (-1.0 if v < -1.0 else (1.0 if v > 1.0 else v)) for v in al]
        kernel = self._kernel
        if kernel is not None:  # the same commands in one C call (ant_kernel.c)
            raw, feet = kernel.step(forces)
        else:
            pb.setJointMotorControlArray(
                self.robot, _REV, pb.TORQUE_CONTROL, forces=forces, physicsClientId=cid
            )
            pb.stepSimulation(physicsClientId=cid)
            raw, feet = self._read_state(), None
        self._steps += 1

        obs, dist, xy = self._calc_state(raw)
        # The original adds the float32-rounded height back to the float64 initial z.
        z0 = self._initial_z
        assert z0 is not None  # set by _calc_state
        alive = float(1 if float(obs[0]) + z0 > 0.26 else -1)
        terminated = alive < 0
        if self._nan_seen:  # the original's "not np.isfinite(state).all()" (inf is clipped)
            terminated = True
        potential_old = self._potential
        self._potential = -dist / DT
        progress = float(self._potential - potential_old)

        # Foot contacts seen now enter the *next* observation, as in the original.
        fc = self._feet_contact
        if feet is None:
            touching = {
                c[3] for c in pb.getContactPoints(self.robot, self.floor, physicsClientId=cid)
            }
            for i, link in enumerate(_FEET):
                fc[i] = 1.0 if link in touching else 0.0
        else:
            for i in range(4):
                fc[i] = 1.0 if feet[i] else 0.0

        if a.dtype == np.float64:  # np.mean's float64 arithmetic, in Python floats
            power = [abs(x * v) for x, v in zip(al, self._speeds, strict=True)]
            electricity = -2.0 * (_sum8(power) / ACT_SIZE)
            electricity += -0.1 * (_sum8([x * x for x in al]) / ACT_SIZE)
        else:  # float32 actions: float32 products and sums, as NumPy does them
            electricity = -2.0 * float(np.abs(a * self.joint_speeds).mean())
            electricity += -0.1 * float(np.square(a).mean())
        joints_at_limit = float(-0.1 * self.joints_at_limit)
        reward = sum([alive, progress, electricity, joints_at_limit, 0.0])
        truncated = self._steps >= self.max_steps and not terminated
        info = {
            "alive": alive,
            "progress": progress,
            "electricity": electricity,
            "joints_at_limit": joints_at_limit,
            "feet_collision": 0.0,
            "x": xy[0],
            "y": xy[1],
        }
        return obs, reward, bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the current frame, (height, width, 3) uint8; None otherwise."""
        if self.render_mode != "rgb_array":
            return None
        return _grab(self, self._width, self._height)

    def close(self) -> None:
        self._stepping = False
        self._kernel = None  # its C handle dies with the connection
        if self._cid >= 0:
            pb.disconnect(physicsClientId=self._cid)
            self._cid = -1

    def __del__(self) -> None:  # worlds are native resources; free them with the env
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may be gone already
            pass

    def joint_positions(self) -> np.ndarray:
        """The 8 joint angles (radians) in action order."""
        js = pb.getJointStates(self.robot, _REV, physicsClientId=self._cid)
        return np.array([s[0] for s in js])

    def torso_position(self) -> tuple[float, float, float]:
        return pb.getBasePositionAndOrientation(self.robot, physicsClientId=self._cid)[0]

    # -- observation: same expressions (and float types) as WalkerBase.calc_state -------
    def _read_state(self) -> list[float]:
        """The raw state through pybullet's Python API, in ant_kernel.h's order (ANT_NOUT)."""
        cid, robot = self._cid, self.robot
        js = pb.getJointStates(robot, _REV, physicsClientId=cid)
        base_pos, base_orn = pb.getBasePositionAndOrientation(robot, physicsClientId=cid)
        pos = [ls[0] for ls in pb.getLinkStates(robot, self._links, physicsClientId=cid)]
        lin_vel = pb.getBaseVelocity(robot, physicsClientId=cid)[0]
        return [
            *(s[0] for s in js),
            *(s[1] for s in js),
            *base_pos,
            *base_orn,
            *lin_vel,
            *(p[0] for p in pos),
            *(p[1] for p in pos),
        ]

    def _calc_state(self, raw: list[float]) -> tuple[np.ndarray, float, tuple[float, float]]:
        # Python-float arithmetic where the original uses it, NumPy calls where it
        # uses NumPy (dot, trig), so every bit agrees; see the docstring.
        mid, rng = self._jmid_l, self._jrange_l
        rel = []
        for k in range(ACT_SIZE):
            rel.append(2 * (raw[k] - mid[k]) / rng[k])
            rel.append(0.1 * raw[ACT_SIZE + k])
        j = np.array(rel, dtype=np.float32)  # unclipped: speeds and limits use these
        jl = j.tolist()
        self._j = j
        self._speeds = jl[1::2]
        lim = _LIMIT32
        self.joints_at_limit = len([v for v in jl[0::2] if v > lim or v < -lim])

        base_pos = raw[16:19]
        base_orn = raw[19:23]
        # np.mean over the original's part order: link 0, torso (base), links 1..19, floor.
        xs = raw[26 : 26 + _N_LINKS]
        ys = raw[26 + _N_LINKS : 26 + 2 * _N_LINKS]
        xs.insert(1, base_pos[0])
        ys.insert(1, base_pos[1])
        xs.append(self._floor_xyz[0])
        ys.append(self._floor_xyz[1])
        bx = _sum22(xs) / 22
        by = _sum22(ys) / 22
        z = base_pos[2]
        if self._initial_z is None:
            self._initial_z = z
        r, p, yaw = pb.getEulerFromQuaternion(base_orn)
        theta = float(np.arctan2(TARGET_Y - by, TARGET_X - bx))
        d = np.array([TARGET_Y - by, TARGET_X - bx])
        dist = math.sqrt(d.dot(d))  # np.linalg.norm's own computation for a 1-D vector
        angle_to_target = theta - yaw
        rot = self._rot  # [[cos, -sin, 0], [sin, cos, 0], [0, 0, 1]] of -yaw
        c, s = np.cos(-yaw), np.sin(-yaw)
        rot[0, 0] = c
        rot[0, 1] = -s
        rot[1, 0] = s
        rot[1, 1] = c
        vx, vy, vz = np.dot(rot, raw[23:26]).tolist()
        vals = [
            z - self._initial_z,
            float(np.sin(angle_to_target)),
            float(np.cos(angle_to_target)),
            0.3 * vx,
            0.3 * vy,
            0.3 * vz,
            r,
            p,
        ]
        vals += jl
        vals += self._feet_contact
        total = sum(vals)  # NaN in, NaN out; only then (or inf - inf) look closer
        self._nan_seen = total != total and any(v != v for v in vals)
        # Clipping after the float32 cast equals clipping before it (±5 are exact); NaN stays.
        obs = np.array(vals, dtype=np.float32)
        np.minimum(obs, 5.0, out=obs)
        np.maximum(obs, -5.0, out=obs)
        return obs, dist, (bx, by)

    @property
    def joint_speeds(self) -> np.ndarray:
        """The 8 joint speed observations (float32), as of the last observation."""
        return self._j[1::2]


class AntFitness:
    """The paper's Ant fitness: sum of the progress term, with the reference early stop.

    Early stop, as the reference code (ndr09/NCHL ``task.py``) writes it: with t the
    0-based index of the step just taken, once ``t > 200`` each step with negative
    progress increments a counter and any other step zeroes it; the episode ends
    once the counter exceeds 30. So counting starts at the 202nd step and the
    earliest stop is after 232 steps.
    ``extras`` reports the env's own return, the distance walked along x and
    the step count.
    """

    def __init__(self, *, after: int = 200, patience: int = 30) -> None:
        self.after = after
        self.patience = patience
        self.start({})

    def start(self, info: dict) -> None:
        self._progress = 0.0
        self._return = 0.0
        self._t = 0
        self._neg = 0
        self._x0 = info.get("x", 0.0)
        self._x = self._x0

    def update(self, reward: float, info: dict) -> bool:
        progress = info["progress"]
        self._progress += progress
        self._return += float(reward)
        self._t += 1
        self._x = info.get("x", self._x)
        if self._t - 1 > self.after:  # the reference's 0-based t
            self._neg = self._neg + 1 if progress < 0.0 else 0
            return self._neg > self.patience
        return False

    @property
    def value(self) -> float:
        return self._progress

    def extras(self) -> dict[str, float]:
        return {
            "env_return": self._return,
            "progress": self._progress,
            "distance_x": float(self._x - self._x0),
            "steps": float(self._t),
        }


PRESETS = {"ant-medium": (28, 128, 64, 8), "ant-high": (28, 256, 128, 8)}  # layer sizes


def _make_env(seed: int | None, *, max_steps: int) -> AntEnv:
    return AntEnv(seed, max_steps=max_steps)


def make_ant_task(
    name: str, *, max_steps: int = MAX_STEPS, hidden: Any = None, **kwargs: Any
) -> Task:
    """Build ``ant-medium`` / ``ant-high`` (η evolved, 1000 steps, AntFitness)."""
    if kwargs:
        raise WnchlError(f"task {name}: unknown option(s) {sorted(kwargs)}")
    if hidden is not None:
        raise WnchlError(f"task {name}: hidden applies to gym: tasks; the Ant presets fix sizes")
    limit = integer(f"task {name}: max_steps", max_steps, lo=1, hi=MAX_INT, error=WnchlError)
    return Task(
        name=name,
        sizes=PRESETS[name],
        fixed_eta=None,
        env_factory=functools.partial(_make_env, max_steps=limit),  # picklable for workers
        fitness_factory=AntFitness,
        max_steps=limit,
        dt=DT,
        options={"env": "AntBulletEnv-v0", "early_stop": "progress<0 for >30 steps after 200"},
        observations=OBSERVATIONS,
        actions=ACTIONS,
        fitness_unit="progress",
    )


for _name in PRESETS:
    register_task(_name, make_ant_task)


# -- rendering ---------------------------------------------------------------------------
def render_frames(
    controller: Controller,
    env: AntEnv,
    *,
    steps: int,
    seed: int | None = 0,
    every: int = 2,
    width: int = 320,
    height: int = 240,
) -> list[np.ndarray]:
    """Run ``controller`` for up to ``steps`` steps and grab an RGB frame every ``every`` steps.

    Uses pybullet's software renderer (ER_TINY_RENDERER), so no display is
    needed. The camera follows the torso from 3 m, 30° above, like the original.
    A fall does not stop the film (the requested length is drawn); the time limit does.
    """
    controller.reset()
    obs, _ = env.reset(seed=seed)
    frames = [_grab(env, width, height)]
    for t in range(1, steps + 1):
        obs, _, terminated, truncated, _ = env.step(controller.step(obs))
        if t % every == 0:
            frames.append(_grab(env, width, height))
        if truncated:
            break
    return frames


def _grab(env: AntEnv, width: int, height: int) -> np.ndarray:
    cid = env.client
    target = env.torso_position()
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=target,
        distance=3.0,
        yaw=0,
        pitch=-30,
        roll=0,
        upAxisIndex=2,
        physicsClientId=cid,
    )
    proj = pb.computeProjectionMatrixFOV(
        fov=60, aspect=width / height, nearVal=0.1, farVal=100.0, physicsClientId=cid
    )
    _, _, px, _, _ = pb.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=proj,
        renderer=pb.ER_TINY_RENDERER,
        physicsClientId=cid,
    )
    return np.reshape(np.asarray(px, dtype=np.uint8), (height, width, 4))[:, :, :3]


def render_policy(
    policy: ControllerSource | Controller,
    task: Task | str,
    out: str | os.PathLike,
    *,
    seconds: float = 5.0,
    seed: int | None = 0,
    width: int = 320,
    height: int = 240,
) -> int:
    """Write a GIF of ``policy`` (or a controller) walking for ``seconds``.

    Returns the number of frames written (one every 2 steps, ~30 frames/s).
    """
    from PIL import Image

    from wnchl.tasks.base import make_task

    if isinstance(task, str):
        task = make_task(task)
    if seconds <= 0:
        raise WnchlError("render: --seconds must be positive")
    from wnchl.tasks.runner import as_controller

    ctrl = as_controller(policy)
    if getattr(ctrl, "n_in", OBS_SIZE) != OBS_SIZE or getattr(ctrl, "n_out", ACT_SIZE) != ACT_SIZE:
        raise WnchlError(
            f"render: the Ant needs a 28-input, 8-output controller, got "
            f"{ctrl.n_in}-...-{ctrl.n_out}"
        )
    every = 2
    env = task.make_env(seed)
    if not isinstance(env, AntEnv):
        env.close()
        raise WnchlError(f"render: task {task.name} is not an Ant task")
    try:
        frames = render_frames(
            ctrl,
            env,
            steps=max(1, round(seconds / DT)),
            seed=seed,
            every=every,
            width=width,
            height=height,
        )
    finally:
        env.close()
    images = [Image.fromarray(f) for f in frames]
    images[0].save(
        out, save_all=True, append_images=images[1:], duration=round(1000 * DT * every), loop=0
    )
    return len(images)
