"""Benchmark runs as processes of their own, a few at a time, each writing its own log.

A benchmark whose runs are resumable keeps its runs apart this way: one crashed or interrupted
run costs only itself, and the same command started again continues what is left.
"""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Iterable


class RunPool:
    """At most ``jobs`` processes at once, one torch thread each (``OMP_NUM_THREADS=1``)."""

    def __init__(self, jobs: int, poll_s: float = 5.0):
        self.jobs, self.poll_s = max(1, int(jobs)), poll_s
        self.running: list[tuple[str, subprocess.Popen, float]] = []

    @property
    def full(self) -> bool:
        return len(self.running) >= self.jobs

    def start(self, name: str, command: list[str], log: Path) -> None:
        """Start ``command``, appending its output to ``log``; says so."""
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "a") as out:
            proc = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT,
                                    env={**os.environ, "OMP_NUM_THREADS": "1", "TQDM_DISABLE": "1"})
        self.running.append((name, proc, time.monotonic()))
        print(f"  started {name}", flush=True)

    def wait(self) -> list[tuple[str, int]]:
        """Wait until at least one run ends (none running: return at once); the ``(name, exit status)``
        of those that ended, each said with its time."""
        ended: list[tuple[str, int]] = []
        while self.running and not ended:
            time.sleep(self.poll_s)
            for item in list(self.running):
                name, proc, started = item
                if proc.poll() is None:
                    continue
                self.running.remove(item)
                ended.append((name, proc.returncode))
                state = "done" if proc.returncode == 0 else f"FAILED ({proc.returncode}), see its log"
                print(f"  {name}: {state} in {(time.monotonic() - started) / 60:.1f} min", flush=True)
        return ended


def run_all(runs: Iterable[tuple[str, list[str], Path]], jobs: int) -> None:
    """Every ``(name, command, log)`` of ``runs``, ``jobs`` at a time, until all have ended."""
    todo = list(runs)
    print(f"{len(todo)} runs to go, {jobs} at a time", flush=True)
    pool = RunPool(jobs)
    while todo or pool.running:
        while todo and not pool.full:
            pool.start(*todo.pop(0))
        pool.wait()
