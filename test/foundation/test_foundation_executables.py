"""Every executable the packages declare is where `ros2 run` looks, runs, and stops cleanly on SIGINT.

The list is read from each ament_python package's setup.py (its console_scripts),
so executables added later are covered without touching this file.
"""
from __future__ import annotations

import ast
import os
import signal
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import pytest
from ros_harness import NodeProcess, RosClient, start_node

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
#: How long the executables run side by side before SIGINT: each must stay up that long.
HOLD_S = 3.0
#: How long each may take to exit after SIGINT.
STOP_TIMEOUT_S = 20.0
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


@dataclass
class Lifecycle:
    """What one long-running executable did when started beside the others and sent SIGINT."""

    proc: NodeProcess
    started: bool = False
    alive_after_hold: bool = False
    exit_code: int | None = None


@pytest.fixture(scope="module")
def lifecycles(tmp_path_factory) -> dict[tuple[str, str], Lifecycle]:
    """Start every long-running executable at once, wait until each is up (a ROS node is in the
    graph under its executable's name; a command-line tool printed its ready line), let them run
    for HOLD_S together, then SIGINT them all. Side by side, the suite pays one start-up, not nine."""
    client = RosClient()
    runs: dict[tuple[str, str], Lifecycle] = {}
    try:
        for package, executable in LONG_RUNNING:
            tmp = tmp_path_factory.mktemp(executable)
            args = [arg.replace("{tmp}", str(tmp)) for arg in START_ARGS.get((package, executable), [])]
            runs[(package, executable)] = Lifecycle(start_node(package, executable, *args, log_dir=tmp))

        def up(key: tuple[str, str], run: Lifecycle) -> bool:
            if key in READY_LINES:
                return READY_LINES[key] in run.proc.log()
            return key[1] in {name for name, _ in client.node.get_node_names_and_namespaces()}

        def settled() -> bool:
            for key, run in runs.items():
                run.started = run.started or (run.proc.alive() and up(key, run))
            return all(run.started or not run.proc.alive() for run in runs.values())

        client.spin_until(settled, timeout=180)
        client.spin_for(HOLD_S)
        for run in runs.values():
            run.alive_after_hold = run.proc.alive()
            if run.alive_after_hold:
                run.proc.popen.send_signal(signal.SIGINT)
        for run in runs.values():
            if run.alive_after_hold:
                try:
                    run.exit_code = run.proc.popen.wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    pass  # still running: exit_code stays None and the test names it
    finally:
        for run in runs.values():
            run.proc.stop()
        client.close()
    return runs


@pytest.mark.ros
@pytest.mark.parametrize(("package", "executable"), LONG_RUNNING, ids=[f"{p}/{e}" for p, e in LONG_RUNNING])
def test_executable_starts_and_stops_cleanly_on_sigint(package, executable, lifecycles):
    run = lifecycles[(package, executable)]
    name = f"{package}/{executable}"
    assert run.started, f"{name} did not start (exit code {run.proc.popen.returncode}):\n{run.proc.log()}"
    assert run.alive_after_hold, f"{name} exited early (code {run.proc.popen.returncode}):\n{run.proc.log()}"
    assert run.exit_code == 0, f"{name} exited with {run.exit_code} on SIGINT:\n{run.proc.log()}"
