"""Benchmarks run side by side each write their section of one report at their end: none is lost."""
import multiprocessing
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import report  # noqa: E402

PER_WRITER = 25


def _write_sections(writer: int) -> None:
    for i in range(PER_WRITER):
        report.write_section(f"writer{writer}_{i}", f"Writer {writer}, section {i}", f"Body {writer}.{i}.",
                             headline=f"figure {writer}.{i}")


def test_sections_written_by_processes_side_by_side_are_all_kept(tmp_path, monkeypatch):
    monkeypatch.setattr(report, "REPORT", tmp_path / "REPORT.md")
    monkeypatch.setattr(report, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(report, "git_revision", lambda: "abc1234")
    report.write_section("first", "First", "Body.")
    context = multiprocessing.get_context("fork")   # the children keep the patched paths
    writers = [context.Process(target=_write_sections, args=(w,)) for w in range(3)]
    for process in writers:
        process.start()
    for process in writers:
        process.join()
        assert process.exitcode == 0
    text = (tmp_path / "REPORT.md").read_text()
    names = [s.name for s in report.sections(text)]
    expected = ["first"] + [f"writer{w}_{i}" for w in range(3) for i in range(PER_WRITER)]
    assert sorted(names) == sorted(expected)
    assert all(f"figure {w}.{i}" in text.split("<!-- BEGIN first -->")[0]   # each in the summary
               for w in range(3) for i in range(PER_WRITER))
    assert not list(tmp_path.glob(".*.partial"))
