"""The tree is the architecture: each layer of uavsim imports only from the layers below it.

Imports are read from the source (inside functions too, as ../shared/tools/import_cycles.py reads
them). The one exception is an import under ``if TYPE_CHECKING:`` (annotations only, never run).
"""

import ast
from pathlib import Path

import uavsim

PACKAGE = Path(uavsim.__file__).resolve().parent  # the checkout's, or the installed wheel's (.ci/wheel-check)

#: bottom to top; a module's layer is the first prefix it matches
LAYERS = [
    ("uavsim.version", "uavsim.extras", "uavsim.physics"),
    ("uavsim.plugin",),
    ("uavsim.scenario",),
    ("uavsim.io",),
    ("uavsim.engine",),
    ("uavsim.record",),
    ("uavsim.viz",),
    ("uavsim.api",),
    ("uavsim.env",),
    ("uavsim.sweep",),
    ("uavsim.paper", "uavsim.benchmark"),
    ("uavsim.cli", "uavsim.__main__", "uavsim"),
]


def layer(module: str) -> int:
    for i, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes if p != "uavsim"):
            return i
    assert module == "uavsim", module
    return len(LAYERS) - 1


def modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def type_checking_nodes(tree) -> set:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def imports(name: str, path: Path, known) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = type_checking_nodes(tree)
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            targets = [f"{base}.{a.name}" for a in node.names]
            targets += [base] if any(t not in known for t in targets) else []
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def test_every_module_has_a_layer():
    for name in modules():
        assert 0 <= layer(name) < len(LAYERS)


def test_no_module_imports_from_a_layer_above_its_own():
    known = modules()
    upward = sorted(f"{name} (layer {layer(name)}) imports {dep} (layer {layer(dep)})"
                    for name, path in known.items() for dep in imports(name, path, known)
                    if layer(dep) > layer(name))
    assert upward == []


def test_the_check_sees_an_upward_import(tmp_path):
    # the rule is not vacuous: an engine module importing the API would be reported
    fake = tmp_path / "uavsim" / "engine" / "x.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("def f():\n    from uavsim.api import simulate\n")
    known = {**modules(), "uavsim.engine.x": fake}
    assert imports("uavsim.engine.x", fake, known) == {"uavsim.api"}
    assert layer("uavsim.api") > layer("uavsim.engine.x")


def test_the_physics_imports_nothing_of_uavsim_but_itself():
    known = modules()
    for name, path in known.items():
        if name.startswith("uavsim.physics"):
            assert all(d.startswith("uavsim.physics") for d in imports(name, path, known)), name
