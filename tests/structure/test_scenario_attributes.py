"""Outside uavsim/scenario, code reads a scenario by attribute (``s.world.grid``), never by string key.

A string key (``s["world"]["grid"]``, ``scenario.get("plugin")``) is found only at run time when it is
misspelled; an attribute of the typed scenario is found by an editor and by the tests. The scan reads the
source of ``uavsim/`` and ``plugins/``: a subscript or ``.get`` with a scenario key as a string constant, on
an expression named like a scenario (``s``, ``scenario``, ``b.scenario``, ``task["scenario"]``) or on such
a read already (``x["world"]["grid"]``).
"""

import ast
import re
from pathlib import Path

import uavsim
from uavsim.scenario.schema import SCHEMA

PACKAGE = Path(uavsim.__file__).resolve().parent
ROOT = PACKAGE.parent
SCANNED = [PACKAGE, ROOT / "plugins"]
EXEMPT = PACKAGE / "scenario"  # the validator works on the plain dict it checks

#: The scenario's keys: the top level, and the tables (whose keys a read after them names).
TOP = set(SCHEMA)
TABLES = {k for k, v in SCHEMA.items() if isinstance(v, dict)} | {"learning", "plugin", "mode_strategies"}
#: The command that writes uavsim/scenario/classes.pyi again.
REMAKE = ("python -c 'from pathlib import Path; import uavsim.scenario.typed as t; from uavsim.scenario.schema import "
          "shape; from uavsim.plugin.manager import build_registry as b, make_plugin_manager as m; "
          "Path(t.__file__).with_name(\"classes.pyi\").write_text(t.stub(shape(b(m([])))))'")
NAMED = re.compile(r"^(s|sc|scen|scenario|\w+_scenario|scenario_\w+)$")


def _key(node) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _named_scenario(node) -> bool:
    if isinstance(node, ast.Name):
        return bool(NAMED.match(node.id))
    if isinstance(node, ast.Attribute):
        return bool(NAMED.match(node.attr))
    return isinstance(node, ast.Subscript) and _key(node.slice) == "scenario"


def _read(node) -> tuple[ast.AST, str] | None:
    """(the expression read from, the key) of ``x["key"]`` or ``x.get("key", ...)``, else None."""
    if isinstance(node, ast.Subscript) and _key(node.slice) is not None:
        return node.value, _key(node.slice)
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
            and node.args and _key(node.args[0]) is not None):
        return node.func.value, _key(node.args[0])
    return None


def _is_table_read(node) -> bool:
    read = _read(node)
    return read is not None and read[1] in TABLES and _named_scenario(read[0])


def string_key_reads(path: Path) -> list[str]:
    """``path:line: source`` of every string-key read of a scenario value in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        read = _read(node)
        if read is None:
            continue
        value, key = read
        if (key in TOP and _named_scenario(value)) or _is_table_read(value):
            found.append(f"{path}:{node.lineno}: {ast.unparse(node)}")
    return found


def scanned_files() -> list[Path]:
    return [p for root in SCANNED for p in sorted(root.rglob("*.py")) if EXEMPT not in p.parents]


def test_no_string_key_reads_of_the_scenario_outside_the_schema():
    files = scanned_files()
    assert len(files) > 30
    found = [hit for p in files for hit in string_key_reads(p)]
    assert not found, "read the scenario by attribute (s.world.grid):\n" + "\n".join(found)


def test_the_scan_sees_every_form_of_a_string_key_read(tmp_path):
    planted = tmp_path / "strategy.py"
    planted.write_text(
        "def f(s, scenario, b, task, params):\n"
        "    a = s['world']['grid']\n"            # a table read, and a read after it
        "    c = scenario.get('plugin', {})\n"
        "    d = b.scenario['steps']\n"
        "    e = task['scenario']['seed']\n"
        "    g = params['name']\n"                # not a scenario: left alone
        "    h = s.world.grid\n"                  # by attribute: left alone
        "    return a, c, d, e, g, h\n", encoding="utf-8")
    found = string_key_reads(planted)
    lines = sorted(int(hit.split(":")[-2]) for hit in found)
    assert lines == [2, 2, 3, 4, 5], found


def test_the_editors_stub_is_the_scenario_shape_of_the_shipped_plugins():
    """uavsim/scenario/classes.pyi (what an editor completes) is made from the same shape as the classes."""
    from uavsim.plugin.manager import build_registry, make_plugin_manager
    from uavsim.scenario.schema import load, shape
    from uavsim.scenario.typed import stub

    registry = build_registry(make_plugin_manager([]))
    text = (PACKAGE / "scenario" / "classes.pyi").read_text(encoding="utf-8")
    assert text == stub(shape(registry)), f"write it again: {REMAKE}"
    s = load(None, registry=registry)
    assert f"class {type(s.world).__name__}(Section):\n    grid: tuple[int, int]\n" in text
    assert "    wildfire: PluginWildfire\n" in text and "    rate_change: PluginRateChange\n" in text
