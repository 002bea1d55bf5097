"""A saved Meshcat replay, opened in a real browser (headless Chromium), draws the robot
and plays: what a user sees when they open the HTML file `simulate` writes."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

# Headless on a machine with no GPU and no network: software WebGL (SwiftShader), and
# none of the background connections a closed network refuses.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=640,480",
)

pytestmark = pytest.mark.needs_tool("chromium")


def _screenshot(page, out_dir, played_ms: int) -> np.ndarray:
    """The page after `played_ms` of (virtual) time, as an RGB array."""
    shot = out_dir / f"after_{played_ms}ms.png"
    subprocess.run(
        [
            CHROMIUM,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={out_dir / f'profile_{played_ms}'}",
            f"--virtual-time-budget={played_ms}",
            f"--screenshot={shot}",
            page.as_uri(),
        ],
        capture_output=True,
        timeout=120,
        check=True,
    )
    return np.asarray(Image.open(shot).convert("RGB")).astype(int)


def _robot_pixels(image: np.ndarray) -> np.ndarray:
    """Where the robot's yellow legs and body (rgba 0.95 0.75 0.1 in the SDF) are drawn."""
    red, green, blue = image[..., 0], image[..., 1], image[..., 2]
    return (red > 150) & (green > 110) & (red - blue > 80)


def test_a_saved_replay_draws_the_robot_and_plays_in_chromium(tmp_path):
    page = tmp_path / "replay.html"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "drake_metaloco.programs.simulate",
            "--scenario",
            "default",
            "--controller",
            "expert:default",
            "--duration",
            "3",
            "--continue-after-fall",
            "--output",
            str(page),
        ],
        capture_output=True,
        timeout=300,
        check=True,
    )
    early = _screenshot(page, tmp_path, 300)
    late = _screenshot(page, tmp_path, 2500)

    robot_early, robot_late = _robot_pixels(early), _robot_pixels(late)
    assert robot_early.sum() > 50 and robot_late.sum() > 50, "the robot is not drawn"
    # The camera follows the robot: it fills a fair part of the view, near the middle,
    # after 2.5 s of walking as at the start.
    height, width = robot_early.shape
    for robot in (robot_early, robot_late):
        rows, columns = np.nonzero(robot)
        assert columns.max() - columns.min() > 0.3 * width, "the robot is too small on screen"
        assert abs((columns.max() + columns.min()) / 2 - width / 2) < 0.25 * width
        assert abs((rows.max() + rows.min()) / 2 - height / 2) < 0.25 * height
    # Between the two moments the legs moved: the robot's own pixels changed (the ground
    # slides by too, under the following camera).
    changed = np.abs(early - late).sum(axis=-1) > 30
    assert changed.sum() > 100, "the replay does not play"
    assert (robot_early ^ robot_late).sum() > 100, "the robot does not move"
    # The ground's grid is drawn, and in a still frame it has slid under the robot: its
    # dark stripes (away from the robot) lie elsewhere at 2.5 s than at 0.3 s.
    ground = np.zeros_like(robot_early)
    ground[height // 2 :] = True
    ground &= ~(robot_early | robot_late)
    stripes_early, stripes_late = (_ground_line_pixels(image) & ground for image in (early, late))
    assert stripes_early.sum() > 0.02 * ground.sum(), "no grid on the ground"
    assert (stripes_early ^ stripes_late).sum() > 0.01 * ground.sum(), "the ground does not slide"
    # No world-frame triad standing still in the view: its blue z axis is hidden.
    assert not _triad_blue_pixels(late).any(), "Meshcat's world triad is shown"


def _ground_line_pixels(image: np.ndarray) -> np.ndarray:
    """The ground grid's dark green-grey stripes (rgba 0.3 0.35 0.3, shaded), not the
    robot's black parts (grey) nor the pale ground between them."""
    red, green, blue = image[..., 0], image[..., 1], image[..., 2]
    return (green < 140) & (green - red >= 8) & (np.abs(red - blue) < 20)


def _triad_blue_pixels(image: np.ndarray) -> np.ndarray:
    red, green, blue = image[..., 0], image[..., 1], image[..., 2]
    return (blue > 180) & (red < 80) & (green < 160)
