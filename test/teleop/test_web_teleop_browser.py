"""web_teleop in a real headless Chromium (Debian's chromium and chromium-driver, driven by selenium),
next to kuka_sim (realtime, with its camera) and demo_recorder: the page shows camera frames and the
goal, the mouse drag and a gamepad move the controller pose, a gamepad button reaches the recorder,
and a scripted person at the keyboard records a successful Kuka-Reach episode into a bag."""
from __future__ import annotations

import io
import re
import shutil

import numpy as np
import pytest

from ros_harness import RosClient, start_node

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = [pytest.mark.ros, pytest.mark.skipif(
    not (CHROMIUM and CHROMEDRIVER), reason="needs Debian's chromium and chromium-driver "
                                            "(apt-get install chromium chromium-driver; .ci/run installs them)")]
SESSION = "browser"
# Reach: aim 2 cm above the target block's centre (the tool point stops at the table's 2 cm limit
# anyway); a key is held while the error on its axis is larger than this.
AIM_ABOVE, DEAD_ZONE = 0.02, 0.01
AXIS_KEYS = (("i", ","), ("j", "l"), ("t", "b"))    # +x/-x, +y/-y, +z/-z (keyboard_teleop's)


class World:
    """The processes, a ROS client listening to what the test needs, and the browser."""

    def __init__(self, tmp_path):
        from dac_msgs.msg import EpisodeGoal, EpisodeSummary
        from geometry_msgs.msg import PoseArray, PoseStamped
        from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
        from std_msgs.msg import Bool

        from dac_ros.web_teleop_node import GOAL_QOS

        self.tmp = tmp_path
        self.procs = [
            start_node("dac_kuka_sim", "kuka_sim", "--ros-args", "-p", "mode:=realtime", "-p", "publish_images:=true",
                       "-p", "image_rate:=10.0", "-p", "max_episode_steps:=300", log_dir=tmp_path),
            start_node("dac_ros", "demo_recorder", "--ros-args", "-p", f"output_dir:={tmp_path}", "-p",
                       f"session:={SESSION}", "-p", "auto_start:=false", "-p", "operator:=browser", log_dir=tmp_path),
            start_node("dac_ros", "web_teleop", "--ros-args", "-p", "web.port:=0", log_dir=tmp_path),
        ]
        self.ros = RosClient("browser_test")
        node = self.ros.node
        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE)
        self.goals, self.summaries, self.poses, self.clutch = [], [], [], []
        self.ee, self.blocks = None, None
        node.create_subscription(EpisodeGoal, "/episode_goal", self.goals.append, GOAL_QOS)
        node.create_subscription(EpisodeSummary, "/episode_summary", self.summaries.append, reliable)
        node.create_subscription(PoseStamped, "/ee_pose", lambda m: setattr(self, "ee", m), reliable)
        node.create_subscription(PoseArray, "/block_poses", lambda m: setattr(self, "blocks", m), reliable)
        node.create_subscription(PoseStamped, "/controller_pose", lambda m: self.poses.append(
            np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])), qos_profile_sensor_data)
        node.create_subscription(Bool, "/controller_clutch", lambda m: self.clutch.append(m.data), reliable)
        self.driver = None

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.log()[-3000:]}" for p in self.procs)

    def wait(self, predicate, what: str, timeout: float = 90.0) -> None:
        def check() -> bool:
            for proc in self.procs:
                assert proc.alive(), f"{proc.name} ended\n{self.logs()}"
            return predicate()

        assert self.ros.spin_until(check, timeout=timeout), f"timed out waiting for {what}\n{self.logs()}"

    def open_page(self) -> None:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        urls = []
        self.wait(lambda: bool(urls.extend(re.findall(r"open (http://\S+) in a browser", self.procs[2].log()))
                               or urls), "web_teleop's URL")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                         "--window-size=1100,800"):
            options.add_argument(argument)
        self.driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
        self.driver.get(urls[0])

    def page(self, expression: str):
        return self.driver.execute_script(f"return {expression};")

    def text(self, element_id: str) -> str:
        from selenium.webdriver.common.by import By

        return self.driver.find_element(By.ID, element_id).text

    def close(self) -> None:
        if self.driver is not None:
            self.driver.quit()
        self.ros.close()
        for proc in self.procs:
            proc.stop()


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    w = World(tmp_path_factory.mktemp("browser"))
    try:
        w.open_page()
        w.wait(lambda: w.page("window.webTeleop.status !== null && window.webTeleop.status.recorder") == "up",
               "the page to see the recorder")
        yield w
    finally:
        w.close()


def test_the_page_shows_camera_frames_and_the_goal(world):
    from PIL import Image
    from selenium.webdriver.common.by import By

    world.wait(lambda: world.page("window.webTeleop.frames") >= 3, "camera frames on the page")
    shot = Image.open(io.BytesIO(world.driver.find_element(By.ID, "camera").screenshot_as_png)).convert("L")
    pixels = np.asarray(shot, dtype=float)
    assert pixels.shape[0] > 100 and pixels.std() > 10, f"a blank camera view (std {pixels.std():.1f})"
    world.wait(lambda: world.goals, "the episode goal")
    goal = world.goals[-1]
    world.wait(lambda: world.text("goal").startswith(goal.description), "the goal on the page")
    assert f"episode {goal.episode_id}" in world.text("goal")


def moved_while_clutched(world, act, axis: int, what: str) -> np.ndarray:
    """Run ``act()``, wait until the controller pose moved 1 cm along +``axis`` with the clutch held;
    returns the motion."""
    world.wait(lambda: world.poses and world.clutch, "the controller pose and clutch")
    start = world.poses[-1]
    act()
    world.wait(lambda: world.poses[-1][axis] - start[axis] > 0.01 and world.clutch[-1], what)
    return world.poses[-1] - start


def test_a_mouse_drag_and_a_gamepad_move_the_pose_with_their_clutch(world):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    pad = world.driver.find_element(By.ID, "pad")
    drag = ActionChains(world.driver).move_to_element(pad).click_and_hold().move_by_offset(0, -60)
    moved = moved_while_clutched(world, drag.perform, 0, "the drag to move +x")     # screen up: +x
    assert moved[1] == 0.0 and moved[2] == 0.0, moved
    ActionChains(world.driver).release().perform()
    world.wait(lambda: not world.clutch[-1], "the clutch released with the button")

    # A gamepad (the Gamepad API, standard mapping) in place of a real one: right stick up, LB held.
    world.page("""(() => {
        const pad = {id: "test pad", connected: true, axes: [0, 0, 0, -1],
                     buttons: Array.from({length: 17}, () => ({pressed: false, value: 0}))};
        pad.buttons[4].pressed = true;
        window.testPad = pad;
        navigator.getGamepads = () => [pad];
    })()""")
    moved = moved_while_clutched(world, lambda: None, 2, "the right stick to move +z")
    assert moved[0] == 0.0 and moved[1] == 0.0, moved
    world.page("(() => { window.testPad.buttons[4].pressed = false; })()")
    world.wait(lambda: not world.clutch[-1], "the clutch released with LB")
    # Back (button 8) is the stop button: the recorder has no episode to stop, and says so on the page.
    world.page("(() => { window.testPad.buttons[8].pressed = true; })()")
    world.wait(lambda: world.text("message").startswith("stop refused"), "the recorder's answer on the page")
    world.page("(() => { window.testPad.connected = false; })()")


def reach_keys(world, target: int) -> set[str]:
    """The motion keys a person would hold now: towards the target block, axis by axis."""
    block = world.blocks.poses[target].position
    ee = world.ee.pose.position
    error = np.array([block.x - ee.x, block.y - ee.y, block.z + AIM_ABOVE - ee.z])
    return {plus if e > 0 else minus for (plus, minus), e in zip(AXIS_KEYS, error) if abs(e) > DEAD_ZONE}


def test_a_scripted_person_at_the_keyboard_records_a_successful_reach_episode(world):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    from dac_ros.bags import find_bags, read_bag, verify_bag

    session = world.tmp / SESSION
    keys = ActionChains(world.driver)
    for _ in range(7):                      # w: 10 % faster each, 0.1 -> 0.19 m/s
        keys.send_keys("w")
    keys.send_keys(" ").perform()           # the clutch on
    world.wait(lambda: world.page("window.webTeleop.status.clutch"), "the clutch")
    goals_before = len(world.goals)
    world.driver.find_element(By.ID, "start").click()
    world.wait(lambda: len(world.goals) > goals_before and world.ee is not None and world.blocks is not None,
               "the new episode's goal")
    goal = world.goals[-1]
    assert goal.task == "KukaReach-v0" and goal.description == f"reach the {goal.target_colour} block"
    world.wait(lambda: world.text("goal").startswith(goal.description), "the new goal on the page")

    held: set[str] = set()

    def steer() -> bool:
        if any(s.episode_id == goal.episode_id for s in world.summaries):
            return True
        want = reach_keys(world, goal.target)
        if want != held:
            chain = ActionChains(world.driver)
            for key in held - want:
                chain.key_up(key)
            for key in want - held:
                chain.key_down(key)
            chain.perform()
            held.clear()
            held.update(want)
        return False

    world.wait(steer, "the episode to end", timeout=120)
    release = ActionChains(world.driver)
    for key in held:
        release.key_up(key)
    release.send_keys(" ").perform()
    summary = next(s for s in world.summaries if s.episode_id == goal.episode_id)
    assert summary.success, f"the episode ended without success after {summary.length} steps"

    world.wait(lambda: any((bag / "metadata.yaml").exists() for bag in session.glob("episode_*"))
               and not list(session.glob("*.partial")), "the episode's bag")
    bags = find_bags([session])
    assert len(bags) == 1 and verify_bag(bags[0]) == []
    contents = read_bag(bags[0])
    [episode] = contents.episodes
    assert episode.success and episode.terminated and episode.target == goal.target
    assert (episode.episode_id, episode.length) == (goal.episode_id, summary.length)
    assert episode.metadata["operator"] == "browser"
    assert "/controller_pose" in contents.topics and "/controller_clutch" in contents.topics
    world.wait(lambda: world.text("last-result").startswith("success"), "the result on the page")
