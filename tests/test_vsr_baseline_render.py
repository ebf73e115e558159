"""PhaseSin baseline and the Pillow renderer."""

import math

import numpy as np
import pytest
from PIL import Image

from wnchl.errors import WnchlError
from wnchl.tasks import make_task, rollout
from wnchl.tasks.vsr import is_baseline, make_baseline
from wnchl.tasks.vsr.phasesin import parse_spec
from wnchl.tasks.vsr.render import render_policy


def test_phasesin_signal_by_hand():
    task = make_task("vsr-biped-medium")
    ctrl = make_baseline("phasesin:f=2,phi=0.5", task)
    assert (ctrl.n_in, ctrl.n_out) == (20, 10)
    ctrl.reset()
    first = ctrl.step(np.zeros(20))
    # Biped voxels in grid order: columns 0,3 | 0..3 | 0..3; t = 1/60 s at the first call.
    cols = [0, 3, 0, 1, 2, 3, 0, 1, 2, 3]
    want = [math.sin(2 * math.pi * 2 * (1 / 60) + 0.5 * x) for x in cols]
    assert first.tolist() == pytest.approx(want, abs=1e-15)
    second = ctrl.step(np.zeros(20))
    assert second[0] == pytest.approx(math.sin(2 * math.pi * 2 * (2 / 60)))
    ctrl.reset()
    assert np.array_equal(ctrl.step(np.zeros(20)), first)


def test_phasesin_specs():
    assert is_baseline("phasesin") and is_baseline("phasesin:f=1") and not is_baseline("x.npz")
    assert parse_spec("phasesin") == {"f": 1.0, "phi": 0.0, "a": 1.0}
    assert parse_spec("phasesin:f=1.5, phi=-0.5,a=0.5") == {"f": 1.5, "phi": -0.5, "a": 0.5}
    for bad in ("phasesin:g=1", "phasesin:f=x", "phasesin:f", "phasesin:a=2", "phasesin:f=nan"):
        with pytest.raises(WnchlError):
            parse_spec(bad)
    with pytest.raises(WnchlError):
        make_baseline("phasesin", _not_vsr())


def _not_vsr():
    from wnchl.tasks.base import Task

    return Task("other", (3, 1), None, env_factory=lambda s: None)


def test_phasesin_in_rollout_moves_the_worm():
    task = make_task("vsr-worm-low", terrain="flat", episode_steps=300)
    f1 = rollout(make_baseline("phasesin:f=1,phi=0.5", task), task, seed=0)
    f0 = rollout(make_baseline("phasesin:a=0", task), task, seed=0)
    # No actuation, no walking: only the landing moves it (5.6 cm: dyn4j's TOI solver
    # pushes a landing square along GJK's normal at the touching corner, not straight up).
    assert abs(f0) < 0.1
    assert abs(f1) > 0.5


def test_render_gif_and_png(tmp_path):
    task = make_task("vsr-biped-high", terrain="hilly-3-30-0")
    gif = tmp_path / "b.gif"
    extras = render_policy("phasesin:f=1,phi=0.5", task, gif, seconds=0.5, fps=20, scale=10)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 11 and im.size == (400, 220)
    assert extras["seconds"] == pytest.approx(31 / 60)
    png = tmp_path / "w.png"
    render_policy(
        make_baseline("phasesin", "vsr-worm-high"), "vsr-worm-high", png, seconds=0.2, colour="area"
    )
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size == (800, 440)
        px = np.asarray(im.convert("RGB"))
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 4  # ground, sky, voxels, masses
    with pytest.raises(WnchlError):
        render_policy("phasesin", task, tmp_path / "x.mp4", seconds=0.1)
