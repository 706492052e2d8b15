"""The READMEs' parameter tables are the nodes' declared parameters and the simulator's settings
(tools/readme_tables.py)."""
import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _tool():
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "tools" / "readme_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_table_is_in_one_readme_and_current():
    tool = _tool()
    marked = []
    for path in tool.READMES:
        text = path.read_text()
        marked += re.findall(r"<!-- params (\w+) -->", text)
        assert tool.render(text) == text, f"{path.name} tables are out of date: run python tools/readme_tables.py"
    assert sorted(marked) == sorted(tool.tables()), marked            # each one, once


def test_a_changed_parameter_shows_up_as_a_stale_table():
    tool = _tool()
    text = (ROOT / "README.md").read_text()
    stale = text.replace("| `seed` |", "| `seed_renamed` |", 1)
    assert stale != text and tool.render(stale) != stale


def test_a_changed_simulator_setting_shows_up_in_the_package_readme():
    tool = _tool()
    text = (ROOT / "src" / "dac_kuka_sim" / "README.md").read_text()
    stale = text.replace("| `reach_distance` | `0.05` |", "| `reach_distance` | `0.5` |", 1)
    assert stale != text and tool.render(stale) == text
