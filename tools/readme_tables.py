"""The READMEs' generated tables: every node's parameters and the simulator's settings, from the
code that declares them.

    python tools/readme_tables.py          # rewrite the tables in the READMEs
    python tools/readme_tables.py --check  # exit 1 if a README is out of date (a test runs this)

A table sits between ``<!-- params NAME -->`` and ``<!-- /params -->``, in README.md or in a
package's README (``sim_config``: ``dac_kuka_sim.config.SimConfig``, in dac_kuka_sim's).
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
READMES = (README, ROOT / "src" / "dac_kuka_sim" / "README.md")


def tables() -> dict[str, str]:
    """``{name: markdown table}`` for every node and the simulator's settings."""
    from dac_kuka_sim import kuka_sim_node
    from dac_kuka_sim.config import SimConfig
    from dac_ros import (dac_learner_node, demo_recorder_node, device_teleop_node, keyboard_teleop_node,
                         synthetic_teleop_node, web_teleop_node)
    from dac_ros.ros_params import dataclass_params, markdown_table

    return {"sim_config": markdown_table(dataclass_params("", SimConfig()), first="setting"),
            "kuka_sim": markdown_table(dataclass_params("", kuka_sim_node.Parameters())),
            "demo_recorder": markdown_table(demo_recorder_node.PARAMS),
            "synthetic_teleop": markdown_table(synthetic_teleop_node.PARAMS),
            "dac_learner": markdown_table(dac_learner_node.PARAMS),
            "device_teleop": markdown_table(device_teleop_node.PARAMS),
            "keyboard_teleop": markdown_table(keyboard_teleop_node.PARAMS),
            "web_teleop": markdown_table(web_teleop_node.PARAMS)}


def render(text: str) -> str:
    """``text`` with every marked table replaced by the generated one."""
    generated = tables()

    def replace(match: re.Match) -> str:
        node = match.group(1)
        if node not in generated:
            raise KeyError(f"README marks a table for unknown name {node!r}")
        return f"<!-- params {node} -->\n{generated[node]}\n<!-- /params -->"

    return re.sub(r"<!-- params (\w+) -->\n.*?<!-- /params -->", replace, text, flags=re.S)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only check; exit 1 if out of date")
    args = parser.parse_args()
    stale = [path for path in READMES if render(path.read_text()) != path.read_text()]
    if args.check:
        for path in stale:
            print(f"{path.relative_to(ROOT)}: tables out of date: run python tools/readme_tables.py", file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        path.write_text(render(path.read_text()))
    return 0

if __name__ == "__main__":
    sys.exit(main())
