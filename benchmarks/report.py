"""Writes benchmark results into the project's benchmark report.

Every benchmark script measures, then calls :func:`write_section` with its name
and a Markdown body. ``benchmarks/REPORT.md`` keeps one section per benchmark,
delimited by HTML comments, so re-running one benchmark replaces its section
and leaves the others alone. Raw numbers go to ``benchmarks/results/<name>.json``
next to it, so the Markdown can be regenerated and compared across runs.

The report opens with a summary, rebuilt from the sections every time one is written
or removed (and by ``python benchmarks/report.py --summary``): one row per section with
its title, headline, command and the date and revision of its "_Measured ..._" line.
A section's headline is the line ``<!-- headline: ... -->`` in it (``write_section``'s
``headline`` argument writes it); its numbers must be the section's own. Its command
is the section's first inline code span that runs ``benchmarks/`` (for merged runs:
the one after "merged by"). Sections named ``appendix_...`` hold history, not
measurements, and are left out of the summary.

    python benchmarks/report.py --summary     # rebuild the summary of REPORT.md by hand
"""
from __future__ import annotations

import argparse
import fcntl
import json
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

BENCH_DIR = Path(__file__).resolve().parent
REPORT = BENCH_DIR / "REPORT.md"
RESULTS = BENCH_DIR / "results"
SUMMARY = "summary"
HEADER = """# dac-ros benchmark report

Each section is written by the script it names (its command is in the section;
run it inside `source tools/env.sh`); re-running a script replaces its section
only, and the summary below is rebuilt from the sections each time
(`python benchmarks/report.py --summary` rebuilds it by hand). Raw numbers are in
`benchmarks/results/`. Timings are medians of repeated runs measured side by side
in one process on the machine named in the section. The appendix at the end is
history, not measurements.
"""
SECTION = re.compile(r"<!-- BEGIN (\S+) -->\n(.*?)<!-- END \1 -->", re.S)
MEASURED = re.compile(r"_Measured (.+?) at revision (\S+) on (.+?)\._")
HEADLINE = re.compile(r"<!-- headline: (.*?) -->")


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


@dataclass(frozen=True)
class Section:
    """One section of the report, as parsed from its text."""

    name: str
    title: str
    text: str                  # everything between the BEGIN and END lines
    measured: str | None       # the date of its "_Measured ..._" line
    revision: str | None
    headline: str | None
    command: str | None

    @property
    def anchor(self) -> str:
        """The heading's link target, as GitHub makes it."""
        return heading_anchor(self.title)

    @property
    def body(self) -> str:
        """The text without its headline comment (what a headline's numbers must come from)."""
        return HEADLINE.sub("", self.text)


def heading_anchor(title: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")


def _command(text: str) -> str | None:
    spans = [m for m in re.finditer(r"`([^`\n]+)`", text) if "benchmarks/" in m.group(1) and "python" in m.group(1)]
    merged = [m for m in spans if text[:m.start()].endswith("merged by ")]
    chosen = (merged or spans)[:1]
    return chosen[0].group(1) if chosen else None


def sections(text: str) -> list[Section]:
    """Every section of a report's text, in order (the summary not included)."""
    found = []
    for match in SECTION.finditer(text):
        name, inner = match.group(1), match.group(2)
        if name == SUMMARY:
            continue
        title = re.search(r"^## (.+)$", inner, re.M)
        measured = MEASURED.search(inner)
        headline = HEADLINE.search(inner)
        found.append(Section(name, title.group(1).strip() if title else name, inner,
                             measured.group(1) if measured else None, measured.group(2) if measured else None,
                             headline.group(1).strip() if headline else None, _command(inner)))
    return found


def _cell(value: str) -> str:
    return value.replace("|", "\\|")


def summary_block(text: str) -> str:
    """The summary section (markers included) of the report ``text``."""
    rows = []
    for s in sections(text):
        if s.name.startswith("appendix_"):
            continue
        rows.append([f"[{_cell(s.title)}](#{s.anchor})", _cell(s.headline) if s.headline else "(none given)",
                     f"`{_cell(s.command)}`" if s.command else "(none given)", s.measured or "?", s.revision or "?"])
    intro = ("Rebuilt from the sections below whenever a script writes its section (or by "
             "`python benchmarks/report.py --summary`): each section's headline figure, the command that "
             "measured it, and the date and revision of its \"_Measured ..._\" line.")
    return (f"<!-- BEGIN {SUMMARY} -->\n## Summary\n\n{intro}\n\n"
            + markdown_table(["section", "headline", "command", "measured", "revision"], rows)
            + f"\n<!-- END {SUMMARY} -->")


def with_summary(text: str) -> str:
    """``text`` with its summary rebuilt (placed before the first section if it had none)."""
    block = summary_block(text)
    pattern = re.compile(rf"<!-- BEGIN {SUMMARY} -->.*?<!-- END {SUMMARY} -->", re.S)
    if pattern.search(text):
        return pattern.sub(lambda _: block, text)
    first = text.find("<!-- BEGIN ")
    if first < 0:
        return text.rstrip() + "\n\n" + block + "\n"
    return text[:first] + block + "\n\n" + text[first:]


def _appended(text: str, section: str) -> str:
    """``text`` with a new ``section`` after the last measured one (before the appendices)."""
    appendix = text.find("<!-- BEGIN appendix_")
    if appendix < 0:
        return text.rstrip() + "\n\n" + section + "\n"
    return text[:appendix] + section + "\n\n" + text[appendix:]


def _rewrite(path: Path, edit: Callable[[str], str], missing: str | None = None) -> str | None:
    """Apply ``edit`` to the text of ``path`` (``missing`` when there is none yet; without it a missing
    file is left alone) and rebuild its summary. One read-modify-write at a time across processes
    (benchmarks run side by side write their sections at their ends: an exclusive lock on the report's
    folder), and the file written whole or not at all (aside, then renamed: a reader never sees half a
    report). Returns the new text (None where nothing was there)."""
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        fcntl.flock(folder, fcntl.LOCK_EX)
        if not path.exists() and missing is None:
            return None
        text = path.read_text() if path.exists() else missing
        new = with_summary(edit(text))
        if new != text:
            partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
            partial.write_text(new)
            os.replace(partial, path)
        return new
    finally:
        os.close(folder)                            # releases the lock


def write_section(name: str, title: str, body_markdown: str, raw: dict[str, Any] | None = None,
                  headline: str | None = None) -> Path:
    """Replace (or append) the section ``name`` of REPORT.md, rebuild the summary, and store ``raw`` as JSON.

    Args:
        name: identifier of the benchmark, e.g. ``"sim_throughput"``; also the JSON file name.
        title: the section's heading.
        body_markdown: the section's content (tables, links to plots).
        raw: the measured numbers, saved to ``results/<name>.json``.
        headline: the section's headline figure for the summary, in words and the body's own numbers.
    Returns:
        The path of the report.
    """
    if name == SUMMARY:
        raise ValueError(f"{SUMMARY!r} is the report's summary, not a section name")
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    section = (f"<!-- BEGIN {name} -->\n## {title}\n\n"
               f"_Measured {stamp} at revision {git_revision()} on {machine_description()}._\n\n"
               + (f"<!-- headline: {headline} -->\n\n" if headline else "")
               + f"{body_markdown.strip()}\n<!-- END {name} -->")
    pattern = re.compile(rf"<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->", re.S)
    _rewrite(REPORT, lambda text: pattern.sub(lambda _: section, text) if pattern.search(text)
             else _appended(text, section), missing=HEADER)
    if raw is not None:
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / f"{name}.json").write_text(json.dumps(raw, indent=2, sort_keys=True) + "\n")
    return REPORT


def remove_section(name: str) -> None:
    """Drop section ``name`` from REPORT.md (e.g. once merged into another); its JSON stays."""
    pattern = re.compile(rf"\n*<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->\n?", re.S)
    _rewrite(REPORT, lambda text: pattern.sub("\n\n", text).rstrip() + "\n")


def markdown_table(header: list[str], rows: list[list[Any]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description="Maintain benchmarks/REPORT.md.")
    parser.add_argument("--summary", action="store_true", help="rebuild the report's summary from its sections")
    parser.add_argument("--report", type=Path, default=None,
                        help="the report to work on (default: benchmarks/REPORT.md)")
    args = parser.parse_args()
    if not args.summary:
        parser.error("nothing to do: give --summary")
    path = args.report or REPORT
    if not path.exists():
        print(f"report.py: error: {path}: no such file", file=sys.stderr)
        return 1
    new = _rewrite(path, lambda text: text)
    print(f"{path}: summary of {len([s for s in sections(new) if not s.name.startswith('appendix_')])} sections")
    return 0


if __name__ == "__main__":
    sys.exit(main())
