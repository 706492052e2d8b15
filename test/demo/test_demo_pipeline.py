"""``make demo``'s pipeline (tools/demo.py) at a tiny budget: every artifact it promises, and Ctrl-C."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--demos", "2", "--steps", "300", "--eval-every", "150", "--eval-episodes", "2", "--validation-episodes", "2",
        "--test-episodes", "3", "--gif-episodes", "1"]


def _demo(out: Path, *args: str, log=subprocess.PIPE) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(ROOT / "tools" / "demo.py"), *TINY, "--out", str(out), *args],
                            stdout=log, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))


def test_tiny_demo_runs_end_to_end_and_leaves_every_artifact(tmp_path):
    import torch
    from PIL import Image

    from dac_ros.bags import read_demonstrations
    from dac_ros.core.agent import DACAgent

    out = tmp_path / "demo"
    proc = _demo(out)
    log, _ = proc.communicate(timeout=400)
    assert proc.returncode == 0, log[-4000:]
    assert "record: " in log and "train: " in log, log            # progress was shown

    demos = read_demonstrations([out / "demos" / "synthetic"], "KukaReach-v0")
    assert len(demos) == 2
    run = out / "run"
    evals = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in evals if r["kind"] == "eval"] == [0, 150, 300]
    agent = DACAgent.from_state_dict(torch.load(run / "checkpoints" / "latest.pt", weights_only=True))
    assert agent.env_steps == 300
    assert json.loads((run / "config.json").read_text())["node"] == "dac_learner"
    assert Image.open(run / "curve.png").format == "PNG"
    gif = Image.open(out / "rollout.gif")
    assert gif.format == "GIF" and gif.n_frames > 10
    report = (out / "report.md").read_text()
    assert (run / "checkpoints" / "best.pt").is_file()
    for promised in (out / "demos" / "synthetic", run / "curve.png", out / "rollout.gif", "held-out episodes",
                     "validation episodes: best.pt (", "; latest.pt (300 env steps): validation success",
                     "wall time", "env steps"):
        assert str(promised) in report, (promised, report)
    deployed = [p for p in (run / "checkpoints" / "best.pt", run / "checkpoints" / "latest.pt")
                if f"checkpoint:={p}`" in report]
    assert len(deployed) == 1, report           # one of the two is named as the one to deploy
    for name in ("record_sim", "synthetic_teleop", "demo_recorder", "train_sim", "dac_learner"):
        assert (out / "logs" / f"{name}.log").is_file(), name

    again = _demo(out)        # a second demo into the same place is refused, nothing is overwritten
    log, _ = again.communicate(timeout=60)
    assert again.returncode != 0 and "previous demo" in log


def test_ctrl_c_stops_every_process(tmp_path, ros_client):
    out, log_path = tmp_path / "demo", tmp_path / "demo.log"
    with open(log_path, "w") as log_file:
        proc = _demo(out, log=log_file)
    started = time.monotonic()
    while time.monotonic() - started < 240:       # wait until the recording is under way: one episode saved
        if "record: 1 episodes saved" in log_path.read_text() or proc.poll() is not None:
            break
        ros_client.spin_for(0.2)
    assert proc.poll() is None, "the demo ended before it was interrupted:\n" + log_path.read_text()[-3000:]
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    log = log_path.read_text()
    assert proc.returncode == 130, log[-3000:]
    assert "interrupted" in log

    def ours_left() -> set[str]:
        names = {n for n, _ in ros_client.node.get_node_names_and_namespaces()}
        return names & {"kuka_sim", "demo_recorder", "synthetic_teleop", "dac_learner"}

    assert ros_client.spin_until(lambda: not ours_left(), timeout=20), ours_left()
