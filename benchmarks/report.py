"""Writes benchmark results into the project's benchmark report.

Every benchmark script measures, then calls :func:`write_section` with its name
and a Markdown body. ``benchmarks/REPORT.md`` keeps one section per benchmark,
delimited by HTML comments, so re-running one benchmark replaces its section
and leaves the others alone. Raw numbers go to ``benchmarks/results/<name>.json``
next to it, so the Markdown can be regenerated and compared across runs.
"""
from __future__ import annotations

import json
import platform
import re
import subprocess
import time
from pathlib import Path
from typing import Any

BENCH_DIR = Path(__file__).resolve().parent
REPORT = BENCH_DIR / "REPORT.md"
RESULTS = BENCH_DIR / "results"
HEADER = """# dac-ros benchmark report

Each section is written by the script it names (`python benchmarks/<script>.py`,
inside `source tools/env.sh`); re-running a script replaces its section only.
Raw numbers are in `benchmarks/results/`. Timings are medians of repeated runs
measured side by side in one process on the machine named in the section.
"""


def machine_description() -> str:
    """One line naming the CPU, its core count and the Python/torch versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def git_revision() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=BENCH_DIR, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_section(name: str, title: str, body_markdown: str, raw: dict[str, Any] | None = None) -> Path:
    """Replace (or append) the section ``name`` of REPORT.md and store ``raw`` as JSON.

    Args:
        name: identifier of the benchmark, e.g. ``"sim_throughput"``; also the JSON file name.
        title: the section's heading.
        body_markdown: the section's content (tables, links to plots).
        raw: the measured numbers, saved to ``results/<name>.json``.
    Returns:
        The path of the report.
    """
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    section = (f"<!-- BEGIN {name} -->\n## {title}\n\n"
               f"_Measured {stamp} at revision {git_revision()} on {machine_description()}._\n\n"
               f"{body_markdown.strip()}\n<!-- END {name} -->")
    text = REPORT.read_text() if REPORT.exists() else HEADER
    pattern = re.compile(rf"<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->", re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: section, text)
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    REPORT.write_text(text)
    if raw is not None:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / f"{name}.json").write_text(json.dumps(raw, indent=2, sort_keys=True) + "\n")
    return REPORT


def remove_section(name: str) -> None:
    """Drop section ``name`` from REPORT.md (e.g. once merged into another); its JSON stays."""
    if REPORT.exists():
        pattern = re.compile(rf"\n*<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->\n?", re.S)
        REPORT.write_text(pattern.sub("\n\n", REPORT.read_text()).rstrip() + "\n")


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)
