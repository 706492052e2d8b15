"""kuka_sim with gui:=true opens pybullet's window on a display: under Xvfb (Debian's xvfb, which
.ci/run installs), a screenshot of the display shows the scene, and the arm moves in it."""
from __future__ import annotations

import os
import shutil
import subprocess
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(shutil.which("Xvfb") is None or shutil.which("import") is None,
                                 reason="needs Xvfb and ImageMagick's import (Debian's xvfb, imagemagick)")]

SCREEN = (1024, 768)     # pybullet's window is 1024 x 768


@pytest.fixture
def display(tmp_path):
    """A virtual X display of its own (-displayfd: Xvfb picks a free number and says which)."""
    read, write = os.pipe()
    xvfb = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", f"{SCREEN[0]}x{SCREEN[1]}x24",
                             "-nolisten", "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as answer:
        number = answer.readline().strip()
    assert number, "Xvfb did not start"
    yield f":{number}"
    xvfb.terminate()
    xvfb.wait(10)


def screenshot(display: str, path) -> np.ndarray:
    subprocess.run(["import", "-display", display, "-window", "root", str(path)], check=True, timeout=60)
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def orange_pixels(image: np.ndarray) -> int:
    """Pixels of the IIWA's orange links (nothing else in the scene is orange)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.sum((r > 150) & (g > 50) & (g < 150) & (b < 70)))


def green_pixels(image: np.ndarray) -> int:
    """Pixels of the green block (the floor is blue and white, the sky lavender, the arm blue and orange)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.sum((g > 90) & (g > 1.6 * np.maximum(r, b))))


def test_gui_opens_a_window_showing_the_scene_and_the_arm_moves_in_it(node_process, ros_client, display, tmp_path):
    from sim.test_sim_node import SimClient

    proc = node_process("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "gui:=true", "-p", "auto_reset:=false",
                        env={"DISPLAY": display})
    sim = SimClient(ros_client, proc)
    sim.wait_ready(timeout=120)
    sim.reset(target=0, seed=3)
    ros_client.spin_for(1.0)                  # the window draws its first frames
    before = screenshot(display, tmp_path / "before.png")
    assert before.std() > 10, "the display is blank"
    assert orange_pixels(before) > 1000, "no arm in the window"
    assert green_pixels(before) > 30, "no green block in the window"
    for _ in range(12):                       # the arm moves: sideways and down, 12 control steps
        sim.step(np.array([0.0, 1.0, -1.0], np.float32))
    deadline = time.monotonic() + 5
    changed = 0
    while time.monotonic() < deadline and changed < 500:
        ros_client.spin_for(0.3)
        after = screenshot(display, tmp_path / "after.png")
        changed = int(np.sum(np.abs(after - before).max(axis=-1) > 40))
    assert changed >= 500, f"only {changed} pixels changed while the arm moved"
    assert proc.stop() == 0, proc.log()
