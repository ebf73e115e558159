"""Headless rendering of VSR episodes with Pillow: an animated GIF or one PNG frame.

Voxels are drawn as the polygon through their outer corners, coloured by the
actuation signal (red = contract, blue = expand) or by the area ratio, with
their corner masses, the ground profile and the lidar rays. The camera follows
the robot's centre.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from wnchl.errors import WnchlError
from wnchl.tasks.base import Task, make_task
from wnchl.tasks.runner import Controller, ControllerSource, as_controller
from wnchl.tasks.vsr.env import DT, VSREnv
from wnchl.tasks.vsr.fitness import DisplacementFitness
from wnchl.tasks.vsr.phasesin import is_baseline, make_baseline

VIEW_W, VIEW_H = 40.0, 22.0  # metres shown
SKY = (245, 247, 250)
GROUND = (120, 100, 80)
MASS = (40, 40, 40)
RAY = (0, 160, 0)


Colour = tuple[int, int, int]


def _lerp(c0: Colour, c1: Colour, t: float) -> Colour:
    (r0, g0, b0), (r1, g1, b1) = c0, c1
    return round(r0 + (r1 - r0) * t), round(g0 + (g1 - g0) * t), round(b0 + (b1 - b0) * t)


def _voxel_colour(value: float, mode: str) -> Colour:
    if mode == "area":  # area ratio 0.775 → red, 1 → white, 1.225 → blue
        value = float(np.clip((1.0 - value) / 0.225, -1.0, 1.0))
    white, red, blue = (235, 235, 235), (215, 60, 50), (50, 90, 215)
    return _lerp(white, red, value) if value >= 0 else _lerp(white, blue, -value)


def draw_frame(
    env: VSREnv,
    *,
    scale: float = 20.0,
    colour: str = "actuation",
    lidar: bool = True,
    label: str = "",
) -> Image.Image:
    """Draw the env's current state; ``scale`` in pixels per metre."""
    t, built = env.terrain, env.built
    if t is None or built is None:
        raise WnchlError("draw_frame: the env has no world yet (reset it first)")
    w, h = int(VIEW_W * scale), int(VIEW_H * scale)
    s = env.sensors
    cx = float(s.centres[:, 0].mean())
    # Follow the robot in x; keep the ground under it near the bottom of the frame.
    x0 = cx - VIEW_W / 2
    y0 = min(float(t.height_at(cx)), float(s.corners[..., 1].min())) - 4.0

    def px(x: float, y: float) -> tuple[float, float]:
        return ((x - x0) * scale, h - (y - y0) * scale)

    img = Image.new("RGB", (w, h), SKY)
    d = ImageDraw.Draw(img)
    keep = (t.xs >= x0 - 100) & (t.xs <= x0 + VIEW_W + 100)
    idx = np.flatnonzero(keep)
    if len(idx):
        lo, hi = max(idx[0] - 1, 0), min(idx[-1] + 1, len(t.xs) - 1)
        pts = [px(x, y) for x, y in zip(t.xs[lo : hi + 1], t.ys[lo : hi + 1], strict=True)]
        bottom = h + 10
        d.polygon(pts + [(pts[-1][0], bottom), (pts[0][0], bottom)], fill=GROUND)
    values = env.action if colour == "actuation" else s.area_ratio
    for i, quad in enumerate(s.corners):
        d.polygon(
            [px(x, y) for x, y in quad],
            fill=_voxel_colour(float(values[i]), colour),
            outline=(90, 90, 90),
        )
    for shapes in built.corner_shapes:
        for shape in shapes:
            body = shape.body
            assert body is not None  # every corner square is on its body
            d.polygon([px(*body.local_to_world(v)) for v in shape.get_vertices()], fill=MASS)
    if lidar:
        for (sx, sy), (ex, ey) in s.lidar_rays():
            d.line([px(sx, sy), px(ex, ey)], fill=RAY, width=1)
    if label:
        d.text((8, 8), label, fill=(0, 0, 0))
    return img


def _controller(
    policy_or_controller: ControllerSource | Controller | str, task: Task
) -> Controller:
    if isinstance(policy_or_controller, str):
        if not is_baseline(policy_or_controller):
            raise WnchlError(f"cannot render {policy_or_controller!r}: not a policy or baseline")
        return make_baseline(policy_or_controller, task)
    return as_controller(policy_or_controller)


def render_policy(
    policy_or_controller: ControllerSource | Controller | str,
    task: Task | str,
    out: str | Path,
    *,
    seconds: float = 20.0,
    seed: int = 0,
    fps: float = 20.0,
    scale: float = 20.0,
    colour: str = "actuation",
    lidar: bool = True,
) -> dict[str, float]:
    """Run ``seconds`` of an episode and write ``out``: a GIF, or the last frame if ``.png``.

    ``policy_or_controller`` is a policy, a controller, or a baseline spec such as
    ``"phasesin:f=1,phi=0.5"``. Returns the fitness extras of the rendered stretch.
    """
    if isinstance(task, str):
        task = make_task(task)
    if colour not in ("actuation", "area"):
        raise WnchlError(f"colour must be 'actuation' or 'area', got {colour!r}")
    if not seconds > 0:
        raise WnchlError(f"seconds must be > 0, got {seconds}")
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise WnchlError(f"render output must end with .gif or .png, got {out.name!r}")
    ctrl = _controller(policy_or_controller, task)
    env = task.make_env(seed)
    if not isinstance(env, VSREnv):
        raise WnchlError(f"task {task.name!r} is not a VSR task")
    fit = DisplacementFitness()
    steps = max(1, int(round(seconds / DT)))
    every = max(1, int(round(1.0 / (fps * DT))))
    frames: list[Image.Image] = []
    ctrl.reset()
    obs, info = env.reset(seed=seed)
    fit.start(info)

    def label() -> str:
        return f"{task.name}  t={info['t']:5.2f}s  dx={info['x'] - info['x0']:+.2f}m"

    if suffix == ".gif":
        frames.append(draw_frame(env, scale=scale, colour=colour, lidar=lidar, label=label()))
    for k in range(steps):
        obs, _, term, trunc, info = env.step(ctrl.step(obs))
        fit.update(0.0, info)
        if suffix == ".gif" and (k + 1) % every == 0:
            frames.append(draw_frame(env, scale=scale, colour=colour, lidar=lidar, label=label()))
        if term or trunc:
            break
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        draw_frame(env, scale=scale, colour=colour, lidar=lidar, label=label()).save(out)
    else:
        pal = [f.convert("P", palette=Image.Palette.ADAPTIVE, colors=64) for f in frames]
        pal[0].save(
            out,
            save_all=True,
            append_images=pal[1:],
            duration=int(1000 / fps),
            loop=0,
            optimize=False,
        )
    env.close()
    return fit.extras()
