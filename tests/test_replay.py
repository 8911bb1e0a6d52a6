"""Replay pages: one self-contained HTML file whose canvas, rendered by headless Chromium,
shows the robot and the obstacles in their exact colours, where the trajectory puts them."""
import json
import os
import re
import shutil
import subprocess

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import PRESETS
from seanav_jax.experiments import replay
from seanav_jax.io.policy import example_observation, save_policy
from seanav_jax.io.replay_page import OBSTACLE_RGB, ROBOT_RGB, WALL_RGB
from seanav_jax.ppo.networks import init_policy

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SCENE = {"name": "line", "arena": {"size": [8.0, 6.0]},
         "obstacles": [{"shape": "box", "center": [1.5, 1.5], "size": [1.0, 0.8], "yaw": 0.3},
                       {"shape": "cylinder", "center": [-1.0, -1.5], "radius": 0.4}],
         "trials": [{"start": [-2.5, 0.0, 0.0], "goal": [3.0, 0.0]}]}


def _one_line_error(capsys, args, *needles):
    """replay.main(args) exits with code 2 and one stderr line holding every needle (in-process: fast)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        replay.main(args)
    err = capsys.readouterr().err
    lines = [l for l in err.splitlines() if l.strip()]
    assert e.value.code == 2 and len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]


def _forward_policy(path, speed=1.0):
    """A tiny-preset policy file whose mean command is (speed, 0, 0) whatever it sees."""
    cfg = PRESETS["tiny"]
    p = init_policy(jax.random.PRNGKey(0), example_observation(cfg), cfg.ppo.network)
    last = p["actor"]["mlp"][-1]
    p["actor"]["mlp"][-1] = {"w": jnp.zeros_like(last["w"]), "b": jnp.asarray([speed, 0.0, 0.0], jnp.float32)}
    save_policy(path, jax.tree.map(lambda x: x[None], p), cfg, {"note": "test"})
    return path


def _page_data(html_text):
    m = re.search(r'<script type="application/json" id="replay-data">(.*?)</script>', html_text, re.S)
    return json.loads(m.group(1))


def _screenshot(page, png, frame=None):
    if CHROMIUM is None:  # .ci/run installs it: in CI a missing browser fails, unless that install failed
        fail = os.environ.get("CI") and not os.environ.get("SEANAV_CHROMIUM_UNAVAILABLE")
        (pytest.fail if fail else pytest.skip)("chromium is not installed and could not be (apt-get install chromium)")
    url = page.resolve().as_uri() + (f"#t={frame}" if frame is not None else "")
    proc = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                           "--force-device-scale-factor=1", "--force-color-profile=srgb",
                           f"--screenshot={png}", "--window-size=800,820", url],
                          capture_output=True, text=True, timeout=120)
    assert png.exists() and png.stat().st_size > 0, proc.stderr[-1500:]
    import matplotlib.image

    img = matplotlib.image.imread(png)
    return np.round(img[..., :3] * 255).astype(np.int16)


def _mask(img, rgb):
    return np.all(img == np.asarray(rgb, np.int16), axis=-1)


def _drawn(img, min_pixels=300):
    """The pixel check: pixels of the robot's, the obstacles' and the walls' exact fill colours."""
    counts = {name: int(_mask(img, rgb).sum()) for name, rgb in
              (("robot", ROBOT_RGB), ("obstacle", OBSTACLE_RGB), ("wall", WALL_RGB))}
    return counts, all(v >= min_pixels for v in counts.values())


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("replay")
    scene = tmp / "line.json"
    scene.write_text(json.dumps(SCENE))
    out = tmp / "page.html"
    assert replay.main(["--scene", str(scene), "--policy", str(_forward_policy(tmp / "p.npz")), "--horizon", "1.5",
                        "--out", str(out), "--export-scene", str(tmp / "line_out.glb")]) == 0
    assert (tmp / "line_out.glb").stat().st_size > 0
    return out


def test_page_is_self_contained_and_holds_the_trajectory(page):
    text = page.read_text()
    assert "://" not in text  # no http(s):// script, style, image or font
    assert not re.search(r"<script[^>]*\bsrc=|<link\b|@import|url\(", text)
    d = _page_data(text)
    n = len(d["pose"])
    assert n == 1 + d["steps"] == 1 + round(1.5 / 0.02)  # no goal reached: the whole horizon
    assert len(d["rays"]) == n and len(d["rays"][0]) == 31 and len(d["command"]) == n - 1
    assert len(d["collision"]) == n and len(d["obstacles"]) == 4 + 2
    np.testing.assert_allclose(d["command"][0], [1.0, 0.0, 0.0], atol=1e-4)
    assert d["pose"][-1][0] - d["pose"][0][0] > 1.0  # drove forward about 1.3 m
    assert len(d["body"]) == len(d["expanded"]) == 3


def test_headless_chromium_draws_robot_and_obstacles_where_the_data_puts_them(page, tmp_path):
    first = _screenshot(page, tmp_path / "first.png")
    counts, ok = _drawn(first)
    assert ok, counts
    last = _screenshot(page, tmp_path / "last.png", frame="end")
    assert _drawn(last)[0]["obstacle"] == counts["obstacle"]  # the robot never overlaps an obstacle here

    # the robot's pixels move by the trajectory's displacement at the page's scale (y flipped)
    d = _page_data(page.read_text())
    scale = min(760 / (2 * d["half_size"][0] + 0.8), 760 / (2 * d["half_size"][1] + 0.8))
    moved = np.subtract(d["pose"][-1][:2], d["pose"][0][:2]) * scale * [1, -1]
    c0 = np.argwhere(_mask(first, ROBOT_RGB)).mean(0)[::-1]
    c1 = np.argwhere(_mask(last, ROBOT_RGB)).mean(0)[::-1]
    np.testing.assert_allclose(c1 - c0, moved, atol=4.0)


def test_pixel_check_fails_for_a_page_whose_canvas_draws_nothing(page, tmp_path):
    text = page.read_text()
    blank = tmp_path / "blank.html"
    blank.write_text(text.replace("drawFrame(t0);", ""))  # the page's only initial draw call
    assert blank.read_text() != text
    counts, ok = _drawn(_screenshot(blank, tmp_path / "blank.png"))
    assert not ok and counts == {"robot": 0, "obstacle": 0, "wall": 0}, counts


def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys):
    scene = tmp_path / "line.json"
    scene.write_text(json.dumps(SCENE))
    out = str(tmp_path / "x.html")
    _one_line_error(capsys, ["--difficulty", "extreme", "--out", out], "extreme", "valid: easy, medium, hard")
    _one_line_error(capsys, ["--scene", str(scene), "--out", str(tmp_path / "x.txt")], "--out", ".html")
    _one_line_error(capsys, ["--scene", str(scene), "--trial", "3", "--out", out], "--trial 3", "valid: 0 to 0")
    _one_line_error(capsys, ["--scene", str(scene), "--difficulty", "easy", "--out", out], "not allowed with")
    _one_line_error(capsys, ["--scene", str(tmp_path / "none.obj"), "--out", out], "none.obj", "file not found")
    _one_line_error(capsys, ["--scene", str(scene), "--out", out, "--export-scene", str(tmp_path / "s.usd")],
                    "s.usd", ".json or .glb")
    assert list(tmp_path.iterdir()) == [scene]
