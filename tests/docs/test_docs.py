"""The documentation: every page's code blocks run as written, and the generated reference covers the code.

The rules for code blocks are in tests/docs/docs_blocks.py. Each page is one test, named by its path; a
failure names the page and the line of the block. ``.ci/run`` builds the site with
``mkdocs build --strict`` (broken links, anchors and docstrings fail it there).
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import re
import shlex
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import conftest
import docs_blocks
from docs_blocks import logical_lines, parse, plan, setup_kind, split_and

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
PAGES = ["README.md"] + sorted(str(p.relative_to(ROOT)) for p in DOCS.rglob("*.md"))


def hooks():
    """docs/_hooks.py, the site's generators, imported by path as MkDocs does."""
    spec = importlib.util.spec_from_file_location("uavsim_docs_hooks", DOCS / "_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_page(page: str, tmp_path: Path, run_slow: bool) -> subprocess.CompletedProcess | None:
    """Run the blocks of ``page`` (a path from the checkout's root) in a fresh folder; None if it has none."""
    steps = plan(parse((ROOT / page).read_text(encoding="utf-8"), page), run_slow)
    if not steps:
        return None
    work = tmp_path / "work"
    work.mkdir()
    for folder in ("scenarios", "examples"):
        shutil.copytree(ROOT / folder, work / folder, ignore=shutil.ignore_patterns("__pycache__", "out"))
    plan_file = tmp_path / "plan.json"
    docs_blocks.write_plan(plan_file, page, work, steps)
    return subprocess.run([sys.executable, docs_blocks.__file__, str(plan_file)], capture_output=True, text=True,
                          timeout=docs_blocks.BLOCK_TIMEOUT_S * (len(steps) + 1), stdin=subprocess.DEVNULL)


# --------------------------------------------------------------------------------------------------
# The pages
# --------------------------------------------------------------------------------------------------

@pytest.mark.slow  # whole CLI runs in subprocesses, a few seconds to minutes a page
@pytest.mark.parametrize("page", PAGES)
def test_page_code_blocks_run(page, tmp_path):
    """Every block of the page runs (sh, python) or is written (titled) or shown (text)."""
    blocks = parse((ROOT / page).read_text(encoding="utf-8"), page)
    for b in blocks:
        if b.missing():
            warnings.warn(f"{page}:{b.line}: block not run: needs {', '.join(b.missing())} (an optional extra)")
    done = run_page(page, tmp_path, run_slow=True)
    if done is None:
        pytest.skip(f"{page} has no block to run")
    assert done.returncode == 0, done.stderr


def _ci_commands() -> list[str]:
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    return [" ".join(_norm(part)) for ln in lines if ln and not ln.startswith("#") for part in split_and(ln)]


def _norm(command: str) -> list[str]:
    return shlex.split(command, comments=True)


def test_readme_setup_and_test_commands_are_what_ci_runs():
    """The README's first set-up block and its first ``pytest`` command are commands .ci/run runs."""
    blocks = [b for b in parse((ROOT / "README.md").read_text(encoding="utf-8"), "README.md") if b.kind == "sh"]
    setup, tests = [], []
    for b in blocks:
        for _, command in logical_lines(b.text):
            for part in split_and(command):
                kind = setup_kind(part)
                if kind == "setup" and _norm(part)[:1] != ["git"] and _norm(part)[:1] != ["cd"]:
                    setup.append((b.line, " ".join(_norm(part))))
                elif kind == "test":
                    tests.append((b.line, " ".join(_norm(part))))
    ci = _ci_commands()
    assert setup, "the README shows no set-up command (python3 -m venv, pip install)"
    assert tests, "the README shows no test command (pytest)"
    first_block = setup[0][0]
    for line, command in (c for c in setup if c[0] == first_block):
        assert command in ci, f"README.md:{line}: {command!r} is not what .ci/run runs ({ci})"
    installs = [c for c in ci if c.startswith("pip install")]
    assert installs and all(any(c == s for _, s in setup) for c in installs), \
        f"the README does not show .ci/run's install {installs}"
    assert tests[0][1] in ci, f"README.md:{tests[0][0]}: the test command {tests[0][1]!r} is not .ci/run's"


def test_ci_builds_the_site_strictly_before_the_tests():
    """.ci/run builds the documentation with ``mkdocs build --strict``, then runs pytest."""
    ci = _ci_commands()
    builds = [k for k, c in enumerate(ci) if c.startswith("mkdocs build") and "--strict" in c.split()]
    assert builds and ci.index("pytest") > builds[0], ci


# --------------------------------------------------------------------------------------------------
# The runner itself, on pages made here
# --------------------------------------------------------------------------------------------------

PAGE = '''# A page

```sh
uavsim validate --runs 2 > validated.txt
```

```python title="helper.py"
ANSWER = 42
```

```python
import helper
text = open("validated.txt").read()
assert text.startswith("ok:"), text
```

```text
ok: this is output, not run
```

```sh
python3 -m venv .venv && . .venv/bin/activate
pip install -e ".[test]"
pytest
```

<!-- docs-test: slow -->
```python
open("slow-ran", "w").write("yes")
```

```python
import os
assert helper.ANSWER == 42 and os.path.exists("slow-ran") == SLOW
```
'''


def _run_text(tmp_path, text, run_slow=True):
    page = tmp_path / "page.md"
    page.write_text(text)
    steps = plan(parse(text, "page.md"), run_slow)
    work = tmp_path / "work"
    work.mkdir()
    plan_file = tmp_path / "plan.json"
    docs_blocks.write_plan(plan_file, "page.md", work, steps)
    return subprocess.run([sys.executable, docs_blocks.__file__, str(plan_file)], capture_output=True, text=True,
                          timeout=600), work


def test_blocks_are_classified_as_the_rules_say():
    blocks = parse(PAGE)
    assert [(b.line, b.kind, b.slow) for b in blocks] == [
        (3, "sh", False), (7, "file", False), (11, "python", False), (17, "shown", False), (21, "sh", False),
        (28, "python", True), (32, "python", False)]
    assert blocks[1].title == "helper.py" and blocks[1].text == "ANSWER = 42\n"
    # The set-up and test commands are not run: the whole block is left out.
    assert [s.line for s in plan(blocks, run_slow=True)] == [3, 7, 11, 28, 32]
    assert [s.line for s in plan(blocks, run_slow=False)] == [3, 7, 11, 32]


@pytest.mark.slow
@pytest.mark.parametrize("slow", [True, False])
def test_runner_runs_a_page_in_order_in_one_folder(tmp_path, slow):
    done, work = _run_text(tmp_path, PAGE.replace("== SLOW", f"== {slow}"), run_slow=slow)
    assert done.returncode == 0, done.stderr
    assert (work / "helper.py").read_text() == "ANSWER = 42\n" and (work / "validated.txt").exists()
    assert (work / "slow-ran").exists() == slow


def test_a_failing_command_names_the_page_line(tmp_path):
    text = "# P\n\n```sh\ntrue\nfalse\ntrue\n```\n"
    done, _ = _run_text(tmp_path, text)
    assert done.returncode == 1 and done.stderr.startswith("page.md:5: sh block of line 3 failed (exit 1)")


def test_a_failing_python_block_names_the_page_line(tmp_path):
    text = "# P\n\n```python\nx = 1\n\nassert x == 2, 'the page says so'\n```\n"
    done, _ = _run_text(tmp_path, text)
    assert done.returncode == 1 and done.stderr.startswith("page.md:3: python block failed")
    assert 'File "page.md", line 6' in done.stderr and "the page says so" in done.stderr


def test_a_fence_without_language_or_end_is_refused():
    with pytest.raises(ValueError, match=r"p.md:3: a fence needs a language"):
        parse("# P\n\n```\nuavsim run\n```\n", "p.md")
    with pytest.raises(ValueError, match=r"p.md:1: the fence is never closed"):
        parse("```sh\nuavsim run\n", "p.md")


def test_indented_blocks_and_longer_fences():
    blocks = parse("1. Step\n\n    ````python\n    x = '```'\n    ````\n")
    assert [(b.lang, b.text) for b in blocks] == [("python", "x = '```'\n")]


def test_setup_commands_leave_a_chain_and_keep_line_numbers():
    from docs_blocks import without_setup

    text = ('python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" && uavsim compare\n'
            "pytest\n"
            "pip install \\\n  pandas\n"
            "uavsim validate\n")
    assert without_setup(text) == "uavsim compare\n:\n:\n:\nuavsim validate\n"


def test_setup_and_test_commands_are_recognised():
    assert [setup_kind(c) for c in ("python3 -m venv .venv", ". .venv/bin/activate", 'pip install -e ".[test]"',
                                    "python -m pip install --upgrade pip", "pytest -m 'not slow'", "uavsim run",
                                    "cd somewhere")] == ["setup"] * 4 + ["test", None, None]
    assert split_and("a && b 'c && d'; e") == ["a", "b 'c && d'", "e"]


# --------------------------------------------------------------------------------------------------
# The generated reference
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def registry():
    from uavsim.plugin.manager import default_registry

    return default_registry()


@pytest.fixture(scope="module")
def keys_page(registry):
    from uavsim.scenario.reference import scenario_keys_markdown

    return scenario_keys_markdown(registry)


def _rows(markdown: str) -> dict[str, list[str]]:
    """First cell (without backticks) -> the row's cells, for every table row of ``markdown``."""
    out = {}
    for ln in markdown.splitlines():
        if ln.startswith("| `"):
            cells = [c.strip() for c in ln.strip("|").split(" | ")]
            out[cells[0].strip("`")] = cells
    return out


def accepted_keys(registry) -> list[str]:
    """Every dotted key validation accepts, walked from the schema and the registry's declarations."""
    from uavsim.scenario.schema import EVENT_KINDS, SCHEMA

    def walk(schema, prefix=""):
        for k, v in schema.items():
            if isinstance(v, dict):
                yield from walk(v, f"{prefix}{k}.")
            elif prefix + k not in ("learning", "plugin", "events"):
                yield prefix + k

    keys = list(walk(SCHEMA))
    keys += [f"learning.{k}" for k in registry.parameters.shared("learning")]
    keys += [f"plugin.{owner}.{k}" for owner, ks in registry.parameters.owners.items() for k in ks]
    keys += ["events[].kind", "events[].time", "events[].rate"] + list(EVENT_KINDS)
    return keys


def test_every_accepted_scenario_key_is_in_the_reference_with_its_meaning(registry, keys_page):
    rows = _rows(keys_page)
    for key in accepted_keys(registry):
        assert key in rows, f"{key} is accepted by validation but missing from the reference"
        assert rows[key][-1].strip(), f"{key}: no meaning in the reference"
    from uavsim.scenario.schema import EVENT_KINDS

    for kind, declared in EVENT_KINDS.items():
        assert all(f"`{k}`" in rows[kind][1] for k in declared.keys), kind


def test_every_key_of_the_reference_is_accepted_by_validation(registry, keys_page):
    """The other way round: giving a listed key its default passes validation (the page invents none)."""
    from uavsim.scenario.schema import defaults, nest, resolve

    d = defaults()
    for key, cells in _rows(keys_page).items():
        if "." not in key or key.startswith(("events[]", "strategies.")):
            continue
        head, _, rest = key.partition(".")
        if head == "plugin":
            owner, name = rest.rsplit(".", 1)
            value = registry.parameters.owners[owner][name].default
        elif head == "learning":
            value = registry.parameters.shared("learning")[rest][1].default
        else:
            value = d[head][rest]
        if value is None:
            continue
        resolve(nest(key, value), "<reference>", registry=registry)


def test_a_key_without_doc_fails_the_reference(registry):
    from uavsim.plugin.params import Key, ParameterSet
    from uavsim.scenario.reference import scenario_keys_markdown
    from uavsim.scenario.schema import SCHEMA

    schema = copy.deepcopy(SCHEMA)
    schema["world"]["undocumented"] = Key("int", 0, "", low=0, high=1)
    with pytest.raises(ValueError, match="world.undocumented has no doc"):
        scenario_keys_markdown(registry, schema=schema)
    schema = copy.deepcopy(SCHEMA)
    schema["blank"] = Key("str", "", "   ")
    with pytest.raises(ValueError, match="blank has no doc"):
        scenario_keys_markdown(registry, schema=schema)
    # A plugin's declaration: ParameterSet.add refuses it, and a Key planted past add fails the page too.
    with pytest.raises(ValueError, match="needs one line of doc"):
        ParameterSet().add("x", "k", "int", 0, "", low=0, high=1)
    from uavsim.plugin.manager import build_registry, make_plugin_manager

    planted = build_registry(make_plugin_manager())
    planted.parameters.owners.setdefault("wildfire", {})["silent"] = Key("int", 0, "", low=0, high=1)
    with pytest.raises(ValueError, match="plugin.wildfire.silent has no doc"):
        scenario_keys_markdown(planted)


def _anchors(page: Path) -> set[str]:
    """The anchors of a Markdown page as the site makes them: explicit ``{#id}``, else the heading's slug."""
    from markdown.extensions.toc import slugify

    out = set()
    for line in page.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*(?:\{#([\w-]+)\})?\s*$", line)
        if m:
            out.add(m.group(2) or slugify(m.group(1), "-"))
    return out


CITED = re.compile(r"docs/((?:[\w-]+/)*[\w-]+\.md)(?:#([\w-]+))?")


def test_every_citation_of_a_docs_page_in_the_code_names_a_page_and_anchor_that_exist():
    """Comments, docstrings, messages and scenario files cite ``docs/PAGE.md#ANCHOR``: each must resolve."""
    cited = 0
    for folder in ("uavsim", "plugins", "tests", "examples", "scenarios"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix not in (".py", ".toml", ".md") or "__pycache__" in path.parts:
                continue
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                for page, anchor in CITED.findall(line):
                    if "PAGE" in page:  # this test's own pattern
                        continue
                    cited += 1
                    target = DOCS / page
                    assert target.exists(), f"{path.relative_to(ROOT)}:{n}: docs/{page} does not exist"
                    assert not anchor or anchor in _anchors(target), \
                        f"{path.relative_to(ROOT)}:{n}: docs/{page} has no anchor #{anchor}"
    assert cited > 50  # the model page is cited throughout the code


def test_the_model_page_holds_every_section_the_code_cites():
    assert {"world", "channel", "time", "energy", "emergency-centre", "priority", "primary-region", "relay-uav",
            "sensing-regions", "sensing-allocation", "flight", "learning", "reward", "runs", "modes", "dynamics",
            "metrics", "authors-code", "decisions"} <= _anchors(DOCS / "model.md")


def test_every_option_of_the_parser_is_in_the_cli_reference():
    from uavsim.cli import build_parser

    h = hooks()
    parser = build_parser()
    page = h.cli_markdown(parser)
    sections = {"": page.split("\n## `uavsim ", 1)[0]}
    for part in page.split("\n## `uavsim ")[1:]:
        sections[part.split("`", 1)[0]] = part
    commands = h.subcommands(parser)
    assert [name for name, _, _ in commands] == list(sections)[1:]
    for name, parser_ in [("", parser)] + [(n, p) for n, _, p in commands]:
        for action in parser_._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            for option in action.option_strings or [action.dest]:
                assert f"`{option}`" in sections[name], f"uavsim {name} {option} is missing"
            assert action.help, f"uavsim {name} {'/'.join(action.option_strings) or action.dest} has no help"


def test_every_exported_name_has_a_docstring():
    """``uavsim.__all__``, the plugin protocol's and the env's: each one's definition has a docstring."""
    h = hooks()
    package = h.load_package()
    for module in ("uavsim", "uavsim.plugin.protocol", "uavsim.env"):
        for name, target in h.exported(package, module):
            assert target.docstring is not None and target.docstring.value.strip(), f"{module}.{name} ({target.path})"


def test_api_pages_render_every_exported_name_once():
    h = hooks()
    package = h.load_package()
    pages = h.api_pages(package)
    entries = [ln.split()[1] for text in pages.values() for ln in text.splitlines() if ln.startswith("::: ")]
    assert len(entries) == len(set(entries)), "an object is rendered on two pages"
    for module in ("uavsim", "uavsim.plugin.protocol", "uavsim.env"):
        for name, target in h.exported(package, module):
            assert target.path in entries, f"{module}.{name}"


def test_a_block_that_needs_a_missing_library_is_not_run_and_one_that_imports_is():
    text = ("# P\n\n<!-- docs-test: slow, needs no_such_module_here -->\n```sh\nfalse\n```\n\n"
            "<!-- docs-test: slow, needs json -->\n```sh\ntrue\n```\n")
    blocks = parse(text, "p.md")
    assert [(b.slow, b.needs, b.missing()) for b in blocks] == [
        (True, ("no_such_module_here",), ["no_such_module_here"]), (True, ("json",), [])]
    assert [s.line for s in plan(blocks, run_slow=True)] == [9]
    assert plan(blocks, run_slow=False) == []


@pytest.mark.parametrize("mark, message", [("fast", "unknown docs-test option 'fast'"),
                                           ("needs torch", "a block that needs an optional library is slow too")])
def test_a_docs_test_mark_it_does_not_know_is_refused(mark, message):
    with pytest.raises(ValueError, match=message):
        parse(f"# P\n\n<!-- docs-test: {mark} -->\n```sh\ntrue\n```\n", "p.md")
