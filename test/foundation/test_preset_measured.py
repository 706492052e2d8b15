"""The teleop preset is the settings the decay benchmark measured under its name: the README's figures
for ``--preset teleop`` come from that variant's runs, so the two must not drift apart."""
from __future__ import annotations

import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import bench_decay  # noqa: E402


def test_the_teleop_preset_is_the_measured_variant():
    from dac_ros.train_cli import parse_args, resolve_settings

    measured = [name for name, (_, what) in bench_decay.VARIANTS.items() if "the teleop preset" in what]
    assert len(measured) == 1
    flags = bench_decay.VARIANTS[measured[0]][0]
    preset = resolve_settings(parse_args(["--preset", "teleop"]))["agent"]
    assert resolve_settings(parse_args(flags))["agent"] == preset
    assert preset != resolve_settings(parse_args([]))["agent"]
