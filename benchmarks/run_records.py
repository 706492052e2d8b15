"""Summaries of finished benchmark runs, kept in the repository so that a benchmark's table can
grow over many machines and days.

A run directory (``runs/...``) holds checkpoints and replay buffers and stays on the machine
that made it. What a report needs of a run is small: its evaluations and its result. A
benchmark whose runs are independent stores that summary here, one JSON file per run, under
``benchmarks/results/records/<section>/<run>.json``, together with the settings that define the
run, the revision and machine it was measured on and when. Its report then takes each run
from the local run directory when there is one and from its record otherwise, and says which
ones it carried over. Records made on different machines merge like any other files (one file
per run, so two machines never edit the same one).

A record is used only while the benchmark still plans that run with the same settings: a run
whose settings changed (more steps, other flags) is measured again.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import report


@dataclass(frozen=True)
class Carried:
    """A run's summary taken from its record, with where it came from."""

    summary: dict[str, Any]
    revision: str
    measured: str
    machine: str

    @classmethod
    def of(cls, row: dict[str, Any]) -> "Carried":
        return cls(row["summary"], row["revision"], row["measured"], row.get("machine", "unknown"))


class RunRecords:
    """The records of one report section: ``save`` a finished run, ``load`` it back.

    ``upgrade`` (optional) reads a record's settings as a run of them is planned now, for a
    benchmark whose settings gain fields over time (each new field's default keeping the run as it
    was): every record is compared and returned with its settings passed through it.
    """

    def __init__(self, section: str, root: Path | None = None,
                 upgrade: Callable[[dict[str, Any]], dict[str, Any]] | None = None):
        self.folder = (root or report.RESULTS / "records") / section   # RESULTS: where this report's results go
        self.upgrade = upgrade

    def path(self, name: str) -> Path:
        return self.folder / (name.replace("/", "--") + ".json")

    def save(self, name: str, settings: dict[str, Any], summary: dict[str, Any],
             revision: str | None = None, machine: str | None = None, measured: str | None = None) -> None:
        """Record run ``name``'s ``summary`` (JSON-able), made with ``settings`` at ``revision`` on
        ``machine`` on the date ``measured`` (defaults: this checkout's, this machine, today). An
        existing record of the same settings and summary is left as it is: the run is the same run."""
        settings, summary = json.loads(json.dumps(settings)), json.loads(json.dumps(summary))   # as read back
        old = self._read(name)
        if old is not None and old["settings"] == settings and old["summary"] == summary:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        row = {"run": name, "settings": settings, "revision": revision or report.git_revision(),
               "measured": measured or time.strftime("%Y-%m-%d", time.gmtime()), "machine": machine or report.machine_description(),
               "summary": summary}
        self.path(name).write_text(json.dumps(row, indent=1, sort_keys=True) + "\n")

    def load(self, name: str, settings: dict[str, Any]) -> Carried | None:
        """Run ``name``'s recorded summary, if it was made with these ``settings``."""
        row = self._read(name)
        if row is None or row["settings"] != settings:
            return None
        return Carried.of(row)

    def rows(self) -> dict[str, dict[str, Any]]:
        """Every record of the section, by run name."""
        rows = (self._read_file(path) for path in sorted(self.folder.glob("*.json"))) if self.folder.exists() else ()
        return {row["run"]: row for row in rows}

    def _read(self, name: str) -> dict[str, Any] | None:
        path = self.path(name)
        return self._read_file(path) if path.exists() else None

    def _read_file(self, path: Path) -> dict[str, Any]:
        try:
            row = json.loads(path.read_text())
        except ValueError as exc:
            raise SystemExit(f"{path}: not a run record ({exc})") from None
        if not isinstance(row, dict) or not {"run", "settings", "summary", "revision", "measured"} <= set(row):
            raise SystemExit(f"{path}: not a run record (needs run, settings, summary, revision and measured)")
        if self.upgrade is not None:
            row["settings"] = self.upgrade(row["settings"])
        return row


def carried_note(carried: dict[str, Carried], where: str) -> str:
    """One sentence saying which runs came from records, and from which revisions and dates."""
    if not carried:
        return ""
    revisions = sorted({c.revision for c in carried.values()})
    dates = sorted({c.measured for c in carried.values()})
    machines = sorted({c.machine for c in carried.values()})
    return (f"{len(carried)} of the runs {'is' if len(carried) == 1 else 'are'} carried from earlier "
            f"measurements (revision"
            f"{'s' if len(revisions) > 1 else ''} {', '.join(revisions)}, {', '.join(dates)}, on "
            f"{'; '.join(machines)}; their records are in `{where}`).")
