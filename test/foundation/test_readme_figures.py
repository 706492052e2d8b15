"""The README's figures come from the benchmark report, and the report's summary from its sections.

Every row of the README's Results table names its report section with a link
``[section_id](benchmarks/REPORT.md#anchor)``; that section must exist (not an appendix), the
anchor must be its heading's, and every number in the row must appear in the section's text
as the section prints it. A section's headline (``<!-- headline: ... -->``, shown in the
report's summary) is held to the same rule.
"""
from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
REPORT = ROOT / "benchmarks" / "REPORT.md"
#: A number as written in prose or a table: digits, thousands commas ("1,376"), decimals; not part of
#: a name ("TD3", "Pendulum-v1") or of a longer number. The sign is not part of it.
NUMBER = re.compile(r"(?<![\w.,])\d+(?:,\d{3})*(?:\.\d+)?(?!\d)")
LINK = re.compile(r"\[(\w+)\]\(benchmarks/REPORT\.md#([\w\-]+)\)")


def _report_module():
    spec = importlib.util.spec_from_file_location("bench_report", ROOT / "benchmarks" / "report.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def numbers(text: str) -> list[str]:
    return NUMBER.findall(text)


def results_rows(readme: str) -> list[str]:
    """The data rows of the first table under the README's ``## Results`` heading."""
    part = readme.split("\n## Results\n", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in part.splitlines() if line.startswith("|")]
    assert len(lines) > 2, "no Results table"
    return lines[2:]


def row_problems(row: str, sections: dict) -> list[str]:
    """What is wrong with one README Results row (empty: it agrees with the report)."""
    links = LINK.findall(row)
    if len(links) != 1:
        return [f"row names {len(links)} report sections, not one: {row}"]
    name, anchor = links[0]
    section = sections.get(name)
    if section is None:
        return [f"row names section {name}, which REPORT.md does not have: {row}"]
    problems = []
    if name.startswith("appendix_"):
        problems.append(f"row quotes the appendix {name}, which holds history, not measurements")
    if anchor != section.anchor:
        problems.append(f"row links #{anchor}, but section {name}'s heading is #{section.anchor}")
    found = set(numbers(section.body))
    figures = LINK.sub("", row)
    problems += [f"{number!r} (row: {figures.strip(' |')[:60]}...) is not in section {name}"
                 for number in numbers(figures) if number not in found]
    return problems


@pytest.fixture(scope="module")
def report():
    return _report_module()


@pytest.fixture(scope="module")
def sections(report):
    return {s.name: s for s in report.sections(REPORT.read_text())}


def test_every_readme_result_names_its_report_section_and_quotes_its_numbers(sections):
    rows = results_rows(README.read_text())
    problems = [p for row in rows for p in row_problems(row, sections)]
    assert problems == []


def test_a_changed_readme_number_or_section_is_caught(sections):
    """Every number of every row is checked: changing any one of them is a problem."""
    for row in results_rows(README.read_text()):
        name = LINK.search(row).group(1)
        found = set(numbers(sections[name].body))
        figures = LINK.sub("", row)
        for match in NUMBER.finditer(figures):
            wrong = match.group() + "7"
            while wrong in found:
                wrong += "7"
            changed = figures[:match.start()] + wrong + figures[match.end():] + LINK.search(row).group(0)
            assert row_problems(changed, sections), f"changing {match.group()} to {wrong} went unseen: {row}"
        assert row_problems(row.replace(f"[{name}]", "[no_such_section]"), sections)


def test_report_sections_have_unique_titles_a_command_and_a_measured_line(sections):
    measured = [s for s in sections.values() if not s.name.startswith("appendix_")]
    titles = [s.title for s in sections.values()]
    assert sorted({t for t in titles if titles.count(t) > 1}) == []
    assert [s.name for s in measured if s.command is None] == []
    assert [s.name for s in measured if s.measured is None or s.revision is None] == []


def test_every_headline_quotes_its_own_section(sections):
    problems = [f"{s.name}: {n!r} of its headline is not in the section"
                for s in sections.values() if s.headline
                for n in numbers(s.headline) if n not in set(numbers(s.body))]
    assert problems == []


def test_the_report_summary_is_current(report):
    text = REPORT.read_text()
    assert report.with_summary(text) == text, "run python benchmarks/report.py --summary"


def test_write_section_rebuilds_the_summary_and_keeps_the_other_sections(report, tmp_path, monkeypatch):
    monkeypatch.setattr(report, "REPORT", tmp_path / "REPORT.md")
    monkeypatch.setattr(report, "RESULTS", tmp_path / "results")
    report.write_section("one", "First benchmark", "Command: `python benchmarks/one.py`. 12 things.",
                         headline="12 things")
    report.write_section("two", "Second benchmark", "Ran `python benchmarks/two.py --fast`: 3 s.", {"s": 3})
    text = (tmp_path / "REPORT.md").read_text()
    rows = [line for line in text.split("<!-- END summary -->")[0].splitlines() if line.startswith("| [")]
    assert len(rows) == 2
    assert "| 12 things | `python benchmarks/one.py` |" in rows[0] and "(#first-benchmark)" in rows[0]
    assert "| (none given) | `python benchmarks/two.py --fast` |" in rows[1]
    report.write_section("one", "First benchmark", "Command: `python benchmarks/one.py --again`. 13 things.",
                         headline="13 things")
    text = (tmp_path / "REPORT.md").read_text()
    assert "13 things | `python benchmarks/one.py --again`" in text and "12 things" not in text
    assert "<!-- BEGIN two -->" in text and text.index("<!-- BEGIN one -->") < text.index("<!-- BEGIN two -->")
    report.remove_section("two")
    text = (tmp_path / "REPORT.md").read_text()
    assert "two.py" not in text and report.with_summary(text) == text


def test_a_new_section_goes_before_the_appendix(report, tmp_path, monkeypatch):
    path = tmp_path / "REPORT.md"
    path.write_text(report.HEADER + "\n<!-- BEGIN appendix_old -->\n## Appendix: old\n\nHistory.\n"
                    "<!-- END appendix_old -->\n")
    monkeypatch.setattr(report, "REPORT", path)
    report.write_section("new", "New benchmark", "Command: `python benchmarks/new.py`.")
    text = path.read_text()
    assert text.index("<!-- BEGIN summary -->") < text.index("<!-- BEGIN new -->") < text.index("appendix_old")
    assert "Appendix: old" not in text.split("<!-- END summary -->")[0]


def test_links_into_the_report_and_within_the_readme_lead_to_headings(report):
    readme, report_text = README.read_text(), REPORT.read_text()

    def anchors(text: str) -> set[str]:
        return {report.heading_anchor(h) for h in re.findall(r"^#{1,6} (.+)$", text, re.M)}

    into_report = set(re.findall(r"\(benchmarks/REPORT\.md#([\w\-]+)\)", readme))
    within_readme = set(re.findall(r"\]\(#([\w\-]+)\)", readme))
    within_report = set(re.findall(r"\]\(#([\w\-]+)\)", report_text))
    assert into_report and within_readme
    assert sorted(into_report - anchors(report_text)) == []
    assert sorted(within_readme - anchors(readme)) == []
    assert sorted(within_report - anchors(report_text)) == []
