"""The README's parameter tables are the nodes' declared parameters (tools/readme_tables.py)."""
import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _tool():
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "tools" / "readme_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_node_has_its_parameter_table_in_the_readme_and_it_is_current():
    tool = _tool()
    text = (ROOT / "README.md").read_text()
    marked = re.findall(r"<!-- params (\w+) -->", text)
    assert sorted(marked) == sorted(tool.tables()), marked
    assert tool.render(text) == text, "README.md tables are out of date: run python tools/readme_tables.py"


def test_a_changed_parameter_shows_up_as_a_stale_table():
    tool = _tool()
    text = (ROOT / "README.md").read_text()
    stale = text.replace("| `seed` |", "| `seed_renamed` |", 1)
    assert stale != text and tool.render(stale) != stale
