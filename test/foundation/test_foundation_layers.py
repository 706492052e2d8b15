"""The packages lean the way the architecture says: each module imports only the layers below it.

Each module is imported in a fresh interpreter and the heavy or ROS packages it pulled in are
read from ``sys.modules``. A teleop node or the recorder that drags in torch starts several
seconds slower for nothing; a ROS-free piece that imports rclpy can no longer be tested, or
used offline, without a ROS graph.
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

#: module -> packages it must not import (directly or through anything it imports).
FORBIDDEN: dict[str, set[str]] = {
    # the ROS-free pieces the nodes adapt
    "dac_ros.settings": {"rclpy", "torch"},
    "dac_ros.teleop": {"rclpy", "torch"},
    "dac_ros.devices": {"rclpy", "torch"},
    "dac_ros.recording": {"rclpy", "torch"},
    "dac_ros.transitions": {"rclpy", "torch"},
    "dac_ros.liveness": {"rclpy", "torch"},
    "dac_ros.synthetic_operator": {"rclpy", "torch"},
    "dac_ros.web_teleop": {"rclpy", "torch"},
    "dac_ros.bags": {"rclpy", "torch"},
    "dac_ros.learner": {"rclpy"},
    "dac_ros.core": {"rclpy"},
    "dac_ros.core.training": {"rclpy"},
    # the nodes that neither learn nor act from a policy
    "dac_ros.keyboard_teleop_node": {"torch"},
    "dac_ros.device_teleop_node": {"torch"},
    "dac_ros.synthetic_teleop_node": {"torch"},
    "dac_ros.web_teleop_node": {"torch"},
    "dac_ros.demo_recorder_node": {"torch"},
    # the simulator library and its node lean on no package of dac_ros's
    "dac_kuka_sim": {"rclpy", "torch", "dac_ros"},
    "dac_kuka_sim.kuka_sim_node": {"torch", "dac_ros"},
}

PROBE = ("import importlib, json, sys; importlib.import_module(sys.argv[1]); "
         "print(json.dumps(sorted({name.split('.')[0] for name in sys.modules})))")


@pytest.fixture(scope="module")
def imported() -> dict[str, set[str]]:
    """Top-level packages in sys.modules after importing each module alone (imported side by side)."""
    procs = {module: subprocess.Popen([sys.executable, "-c", PROBE, module], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True) for module in FORBIDDEN}
    found = {}
    for module, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, f"importing {module} failed:\n{err}"
        found[module] = set(json.loads(out.strip().splitlines()[-1]))
    return found


@pytest.mark.parametrize("module", list(FORBIDDEN))
def test_module_imports_no_layer_above_it(module, imported):
    pulled_in = FORBIDDEN[module] & imported[module]
    assert not pulled_in, f"importing {module} imports {', '.join(sorted(pulled_in))}"


def test_the_probe_sees_what_a_module_imports(imported):
    # The check above is only as good as the probe: the learner node does import torch and rclpy.
    code = subprocess.run([sys.executable, "-c", PROBE, "dac_ros.dac_learner_node"], capture_output=True,
                          text=True, timeout=120)
    assert code.returncode == 0, code.stderr
    assert {"torch", "rclpy", "dac_ros"} <= set(json.loads(code.stdout.strip().splitlines()[-1]))
