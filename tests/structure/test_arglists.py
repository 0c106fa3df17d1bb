"""No positional argument list of more than six items is written in two places.

A long positional list kept in step by hand in a ``def`` and at its call sites (or at two call
sites) drifts: one edit misses a place and the arguments shift silently. Such lists are bundles
now (a numba structref, a NamedTuple, or keywords). The check reads the source with ``ast``:

* a ``def`` counts its positional parameters (``self``/``cls`` not counted);
* a call counts its positional arguments (a ``*args`` is not counted: it writes no list);
* a kernel declaration ``Kernel(f, (a, b, ...))`` counts as a call of ``f`` with the tuple's items,
  which are ``f``'s leading parameters written again.

A name is reported when a list of more than :data:`LIMIT` items is written for it in two places, at
least one of them a call (two defs of one name are two functions, not one list).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TREES = ("uavsim", "plugins")
LIMIT = 6
NOT_COUNTED = ("self", "cls")


def _callee(node: ast.expr) -> str | None:
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Name):
        return node.id
    return None


def written_lists(path: Path) -> list[tuple[str, str, int, str]]:
    """``(kind, name, items, where)`` for every def and call of ``path`` that writes more than LIMIT positional items."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        where = f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            items = [p.arg for p in a.posonlyargs + a.args if p.arg not in NOT_COUNTED]
            if len(items) > LIMIT:
                found.append(("def", node.name, len(items), where))
        elif isinstance(node, ast.Call):
            name = _callee(node.func)
            items = sum(not isinstance(x, ast.Starred) for x in node.args)
            if name is not None and items > LIMIT:
                found.append(("call", name, items, where))
            # Kernel(f, (a, b, ...)): f's leading arguments, written as a tuple
            if (name == "Kernel" and len(node.args) == 2 and isinstance(node.args[1], ast.Tuple)
                    and _callee(node.args[0]) is not None):
                bound = sum(not isinstance(x, ast.Starred) for x in node.args[1].elts)
                if bound > LIMIT:
                    found.append(("call", _callee(node.args[0]), bound, where))
    return found


def twice_written(paths) -> dict[str, list[tuple[str, int, str]]]:
    """Every name whose list of more than LIMIT items is written in two places, one of them a call."""
    places = defaultdict(list)
    for path in paths:
        for kind, name, items, where in written_lists(path):
            places[name].append((kind, items, where))
    return {name: p for name, p in sorted(places.items())
            if len(p) >= 2 and any(kind == "call" for kind, _, _ in p)}


def sources() -> list[Path]:
    return sorted(p for tree in TREES for p in (ROOT / tree).rglob("*.py"))


def test_no_long_positional_list_is_written_twice():
    found = twice_written(sources())
    assert not found, "bundle these lists (a structref, a NamedTuple or keywords):\n" + "\n".join(
        f"  {name}: " + ", ".join(f"{kind} of {items} at {where}" for kind, items, where in p)
        for name, p in found.items())


def test_the_check_reads_the_whole_tree():
    # not vacuous on the tree: it reads the engine's kernels and the plugins (and parses every file)
    names = {str(p.relative_to(ROOT)) for p in sources()}
    assert {"uavsim/engine/slotkernels.py", "uavsim/engine/observations.py", "plugins/qlearning.py",
            "plugins/matching.py"} <= names
    assert len(names) > 50


def test_the_check_catches_a_planted_list(tmp_path):
    planted = tmp_path / "planted.py"
    planted.write_text(
        "def kernel(q, available, state, u, t, epsilon, out):\n    pass\n"   # 7: a def ...
        "def caller():\n    kernel(1, 2, 3, 4, 5, 6, 7)\n"                    # ... and its call
        "def twice():\n    other(1, 2, 3, 4, 5, 6, 7)\n    other(1, 2, 3, 4, 5, 6, 7)\n"  # two calls
        "class A:\n    def method(self, a, b, c, d, e, f):\n        pass\n"  # 6 beside self: fine
        "def spread(xs):\n    A().method(*xs)\n    kernel(*xs)\n"           # a *args writes no list
        "def fused(q, available, alpha, gamma, u, epsilon, tie, out, t, state):\n    pass\n"
        "def declare():\n    return Kernel(fused, (q, available, alpha, gamma, u, epsilon, tie, out))\n")
    found = twice_written([planted])
    assert set(found) == {"kernel", "other", "fused"}
    assert [(kind, items) for kind, items, _ in found["kernel"]] == [("def", 7), ("call", 7)]
    assert [(kind, items) for kind, items, _ in found["fused"]] == [("def", 10), ("call", 8)]
    # six items are allowed in two places; a def alone is one place
    planted.write_text("def f(a, b, c, d, e, g):\n    pass\nf(1, 2, 3, 4, 5, 6)\nf(1, 2, 3, 4, 5, 6)\n"
                       "def h(a, b, c, d, e, g, i):\n    pass\n")
    assert twice_written([planted]) == {}
