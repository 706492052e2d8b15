"""Every executable the packages declare is where `ros2 run` looks, runs, and stops cleanly on SIGINT.

The list is read from each ament_python package's setup.py (its console_scripts),
so executables added later are covered without touching this file.
"""
from __future__ import annotations

import ast
import os
import signal
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Extra arguments an executable needs to start in a test ("{tmp}" is a scratch directory).
START_ARGS: dict[tuple[str, str], list[str]] = {
    ("dac_ros", "demo_recorder"): ["--ros-args", "-p", "output_dir:={tmp}"],
    ("dac_ros", "dac_train"): ["--run-dir", "{tmp}/run"],
    ("dac_ros", "dac_learner"): ["--ros-args", "-p", "scripted_demos:=2", "-p", "run_dir:={tmp}/run"],
    ("dac_ros", "web_teleop"): ["--ros-args", "-p", "web.port:=0"],
}
# Programs that are no ROS node: the line they print once they are running.
READY_LINES: dict[tuple[str, str], str] = {
    ("dac_ros", "dac_train"): "run directory",
}
# Command-line tools that do one job and exit rather than run until stopped:
# each must succeed with these arguments instead of waiting for SIGINT.
ONE_SHOT_TOOLS: dict[tuple[str, str], list[str]] = {
    ("dac_ros", "dac_bag"): ["--help"],
}


def ament_python_packages() -> list[Path]:
    """Package directories under src/ whose package.xml says build_type ament_python."""
    found = []
    for manifest in sorted((ROOT / "src").glob("*/package.xml")):
        build_type = ET.parse(manifest).getroot().findtext("export/build_type")
        if build_type == "ament_python":
            found.append(manifest.parent)
    return found


def declared_console_scripts(package_dir: Path) -> list[str]:
    """Names of the console_scripts in the package's setup.py (read statically, never executed)."""
    tree = ast.parse((package_dir / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "entry_points":
            entry_points = ast.literal_eval(node.value)
            return [spec.split("=", 1)[0].strip() for spec in entry_points.get("console_scripts", [])]
    return []


DECLARED = [(pkg.name, exe) for pkg in ament_python_packages() for exe in declared_console_scripts(pkg)]
LONG_RUNNING = [key for key in DECLARED if key not in ONE_SHOT_TOOLS]


def test_packages_are_discovered():
    names = {pkg.name for pkg in ament_python_packages()}
    assert {"dac_ros", "dac_kuka_sim"} <= names


def test_some_executables_are_declared():
    assert DECLARED, "no console_scripts found in any ament_python package"
    assert set(ONE_SHOT_TOOLS) <= set(DECLARED) and set(START_ARGS) <= set(DECLARED), "stale entries here"


@pytest.mark.parametrize(("package", "executable"), list(ONE_SHOT_TOOLS), ids=[f"{p}/{e}" for p, e in ONE_SHOT_TOOLS])
def test_command_line_tool_runs_and_exits_zero(package, executable):
    import subprocess

    from ros_harness import ROS2RUN

    result = subprocess.run([str(ROS2RUN), package, executable, *ONE_SHOT_TOOLS[(package, executable)]],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip(), "printed nothing"


@pytest.mark.parametrize(("package", "executable"), DECLARED, ids=[f"{p}/{e}" for p, e in DECLARED])
def test_executable_is_where_ros2_run_looks(package, executable):
    from ament_index_python.packages import get_package_prefix

    prefix = Path(get_package_prefix(package))
    assert prefix == ROOT / "install" / package, f"{package} resolved to {prefix}, not this workspace"
    path = prefix / "lib" / package / executable
    assert path.is_file(), f"{path} is missing: run `make setup`"
    assert os.access(path, os.X_OK), f"{path} has no run bit"


@pytest.mark.ros
@pytest.mark.parametrize(("package", "executable"), LONG_RUNNING, ids=[f"{p}/{e}" for p, e in LONG_RUNNING])
def test_executable_starts_and_stops_cleanly_on_sigint(package, executable, node_process, ros_client, tmp_path):
    before = set(ros_client.node.get_node_names_and_namespaces())
    args = [arg.replace("{tmp}", str(tmp_path)) for arg in START_ARGS.get((package, executable), [])]
    proc = node_process(package, executable, *args)

    ready_line = READY_LINES.get((package, executable))

    def started() -> bool:
        if not proc.alive():
            return True
        if ready_line is not None:
            return ready_line in proc.log()
        return bool(set(ros_client.node.get_node_names_and_namespaces()) - before)

    # A ROS node shows up in the graph; a command-line tool prints its ready line; both keep running.
    assert ros_client.spin_until(started, timeout=120), f"{package}/{executable} did not start:\n{proc.log()}"
    assert proc.alive(), f"{package}/{executable} exited early (code {proc.popen.returncode}):\n{proc.log()}"
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline and proc.alive():
        ros_client.spin_for(0.1)
    assert proc.alive(), f"{package}/{executable} exited early (code {proc.popen.returncode}):\n{proc.log()}"
    code = proc.stop(signal.SIGINT, timeout=20)
    assert code == 0, f"{package}/{executable} exited with {code} on SIGINT:\n{proc.log()}"
