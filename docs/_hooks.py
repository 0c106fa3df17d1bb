"""The documentation site's generated pages, and how docstrings are read (an MkDocs ``hooks:`` module).

At every build, :func:`on_files` adds the reference pages made from the code itself: the scenario keys
(from the schema and the plugins' declarations, :mod:`uavsim.scenario.reference`), the command line
(from the argument parser) and the three API pages (one mkdocstrings entry per name of the modules'
``__all__``). None of them is a file in ``docs/``: what the code accepts is what the site says. The table of
the extension points (from their declaration, ``uavsim.plugin.protocol.POINTS``) is on the Plugin API page,
and :func:`on_page_markdown` puts it where a page holds :data:`POINTS_MARKER`.

:class:`SphinxRoles` is a griffe extension for what the docstrings write as reStructuredText and Markdown
would show as it is: a Sphinx role (``:func:`simulate```) becomes a code span linked to the object's
entry where the site has one, a ``docs/model.md#ANCHOR`` citation a link the strict build checks, and a
paragraph of ``>>>`` examples a Python console block.
"""

from __future__ import annotations

import argparse
import importlib
import re
from pathlib import Path

import griffe

ROOT = Path(__file__).resolve().parent.parent

#: The API pages: page -> (title, introduction, the modules whose ``__all__`` the page documents).
API_PAGES = {
    "reference/plugin-api.md": ("Plugin API", "What a plugin author touches: the hooks a plugin implements "
                                "(`uavsim.plugin.hookspec`) and the types it hands in and receives "
                                "(`uavsim.plugin.protocol`). The [how-to](../howto/strategy-plugin.md) walks "
                                "through a whole plugin.", ("uavsim.plugin.protocol",)),
    "reference/envs.md": ("Environments API", "The training environments of `uavsim.env`: the PettingZoo "
                          "`ParallelEnv`, the vector env on the engine's lanes and one UAV as a `gymnasium.Env`. "
                          "The [guide](../guide/envs.md) says how to use them.", ("uavsim.env",)),
    "reference/api.md": ("Python API", "Every name `uavsim` exports (`uavsim.__all__`). The plugin protocol's "
                         "types are documented on the [Plugin API](plugin-api.md) page.", ("uavsim",)),
}

#: Griffe's Sphinx-comment extension: ``#:`` comments above constants are their docstrings.
EXTENSIONS = ("griffe_sphinx",)


# --------------------------------------------------------------------------------------------------
# The API pages
# --------------------------------------------------------------------------------------------------

def load_package() -> griffe.Module:
    """The ``uavsim`` package as griffe reads it for the site (with the ``#:`` comments as docstrings)."""
    loader = griffe.GriffeLoader(extensions=griffe.load_extensions(*EXTENSIONS), search_paths=[str(ROOT)])
    package = loader.load("uavsim")
    loader.resolve_aliases(external=False)
    return package


def exported(package: griffe.Module, module: str) -> list[tuple[str, griffe.Object]]:
    """``[(name, object)]`` for every name of ``module.__all__``, each resolved to where it is defined.

    A name that ``module`` provides only at run time (PEP 562 ``__getattr__``, as ``uavsim.simulate``)
    is found by importing it. A name that can be found neither way raises LookupError: the reference
    must cover the whole of ``__all__``.
    """
    runtime = importlib.import_module(module)
    node = package if module == "uavsim" else package[module.removeprefix("uavsim.")]
    out = []
    for name in runtime.__all__:
        member = node.members.get(name)
        try:
            if member is not None:
                target = member.final_target if member.is_alias else member
            else:
                obj = getattr(runtime, name)
                target = package[f"{obj.__module__}.{obj.__qualname__}".removeprefix("uavsim.")]
        except (griffe.AliasResolutionError, griffe.CyclicAliasError, KeyError, AttributeError) as exc:
            raise LookupError(f"{module}.{name}: griffe cannot find its definition ({exc})") from None
        out.append((name, target))
    return out


def _summary(obj: griffe.Object) -> str:
    text = obj.docstring.value.strip() if obj.docstring else ""
    line = text.split("\n\n")[0].replace("\n", " ")
    return link_model(_roles_to_code(line)).replace("|", "\\|")


def _roles_to_code(text: str) -> str:
    return ROLE.sub(lambda m: f"`{_shown(m.group('target'))}`", text)


def _entry(path: str, heading: str, level: int = 3) -> str:
    return (f"::: {path}\n    options:\n      heading: \"{heading}\"\n      toc_label: \"{heading.rsplit('.', 1)[-1]}\""
            f"\n      heading_level: {level}\n")


_KIND_SECTIONS = (("Functions", griffe.Kind.FUNCTION), ("Classes", griffe.Kind.CLASS),
                  ("Constants", griffe.Kind.ATTRIBUTE), ("Modules", griffe.Kind.MODULE))


def api_pages(package: griffe.Module | None = None) -> dict[str, str]:
    """The Markdown of every page of :data:`API_PAGES`: page -> text.

    Each object is rendered on one page only: a name ``uavsim`` re-exports from the plugin protocol
    appears on the Python API page as a link to its entry on the Plugin API page.
    """
    package = package or load_package()
    top = dict(exported(package, "uavsim"))
    rendered: dict[str, str] = {}  # target path -> page
    pages = {}
    for page, (title, intro, modules) in API_PAGES.items():
        lines = [f"# {title}", "", intro, ""]
        for module in modules:
            lines.append(f"::: {module}\n    options:\n      members: false\n      show_root_heading: false\n"
                         f"      show_root_toc_entry: false\n")
        if page == "reference/plugin-api.md":
            lines += ["## Extension points", "", points_markdown(), ""]
            lines += ["## Hooks", "", "::: uavsim.plugin.hookspec\n    options:\n      heading: "
                      "\"uavsim.plugin.hookspec\"\n      heading_level: 3\n      show_root_toc_entry: false\n"]
        entries = []
        for module in modules:
            for name, target in exported(package, module):
                public = f"uavsim.{name}" if top.get(name) is target else f"{module}.{name}"
                entries.append((public, target))
        elsewhere = [(public, target) for public, target in entries if target.path in rendered]
        own = [(public, target) for public, target in entries if target.path not in rendered]
        if elsewhere:
            lines += ["Also exported here, each documented on the page of the module that defines it:", "",
                      "| name | page | what it is |", "|---|---|---|"]
            for public, target in elsewhere:
                other = rendered[target.path]
                link = f"[{API_PAGES[other][0]}]({Path(other).name})"
                lines.append(f"| [`{public.rsplit('.', 1)[-1]}`][{target.path}] | {link} | {_summary(target)} |")
            lines.append("")
        for section, kind in _KIND_SECTIONS:
            chosen = [(p, t) for p, t in own if t.kind is kind]
            if not chosen:
                continue
            lines += [f"## {section}", ""]
            for public, target in chosen:
                lines.append(_entry(target.path, public))
                rendered[target.path] = page
        other = [(p, t) for p, t in own if t.kind not in dict(_KIND_SECTIONS).values()]
        if other:
            raise LookupError(f"{page}: no section for {', '.join(p for p, _ in other)}")
        pages[page] = "\n".join(lines).rstrip("\n") + "\n"
    # The Python API page is written last, yet it leads the navigation; its table links forward.
    return {page: pages[page] for page in ("reference/api.md", "reference/plugin-api.md", "reference/envs.md")}


# --------------------------------------------------------------------------------------------------
# The extension points
# --------------------------------------------------------------------------------------------------

#: Where a page wants the table of the extension points (replaced at build time by :func:`on_page_markdown`).
POINTS_MARKER = "<!-- uavsim: extension points -->"


def points_markdown(points=None) -> str:
    """The table of the extension points of a declaration (default: ``uavsim.plugin.protocol.POINTS``): what a
    strategy decides, what its factory returns (linked to the protocol it follows), when the engine calls it."""
    from uavsim.plugin.protocol import POINTS

    points = POINTS if points is None else points
    rows = ["| point | a strategy decides | `factory(params)` returns | called |", "|---|---|---|---|"]
    for name, p in points.items():
        protocol = f"{p.protocol.__module__}.{p.protocol.__qualname__}"
        returns = f"`{p.call}` ([`{p.protocol.__name__}`][{protocol}]){p.otherwise}"
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in (f"`{name}`", p.decides, returns, p.called))
                    + " |")
    return "\n".join(rows)


# --------------------------------------------------------------------------------------------------
# The command-line page
# --------------------------------------------------------------------------------------------------

def _help(action: argparse.Action, prog: str) -> str:
    if not action.help:
        return ""
    params = {**vars(action), "prog": prog}
    params = {k: (v.__name__ if hasattr(v, "__name__") else v) for k, v in params.items()}
    return action.help % params


def _argument(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        return "{" + ",".join(map(str, action.choices)) + "}"
    metavar = action.metavar or (action.dest.upper() if action.option_strings else action.dest)
    return metavar if isinstance(metavar, str) else " ".join(metavar)


def _default(action: argparse.Action) -> str:
    d = action.default
    if d is None or d is argparse.SUPPRESS or d is False or d == [] or action.nargs == 0:
        return ""
    return f"`{d}`"


def _usage(parser: argparse.ArgumentParser) -> str:
    # A fixed width: the page must not depend on the terminal of whoever builds it.
    formatter = argparse.HelpFormatter(parser.prog, width=76)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


def _options_table(parser: argparse.ArgumentParser) -> list[str]:
    rows = ["| option | value | default | meaning |", "|---|---|---|---|"]
    for action in parser._actions:
        if action.help is argparse.SUPPRESS or isinstance(action, (argparse._SubParsersAction,
                                                                    argparse._HelpAction)):
            continue
        if action.option_strings:
            name, value = ", ".join(f"`{o}`" for o in action.option_strings), _argument(action)
        else:
            name, value = f"`{action.dest}`", "optional" if action.nargs in ("?", "*") else ""
        cells = (name, f"`{value}`" if value and action.option_strings else value, _default(action),
                 _help(action, parser.prog))
        rows.append("| " + " | ".join(c.replace("|", "\\|").replace("\n", " ") for c in cells) + " |")
    return rows


def subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """``[(name, help, parser)]`` of every subcommand, in the order ``uavsim --help`` lists them."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            out += [(name, helps.get(name) or "", sub) for name, sub in action.choices.items()]
    return out


def cli_markdown(parser: argparse.ArgumentParser) -> str:
    """The Markdown page of the command line: every subcommand, every option, its default and help."""
    out = ["# Command line", "",
           f"Every subcommand and option of `{parser.prog}`, generated from its argument parser when the site "
           f"is built (`{parser.prog} COMMAND --help` prints the same). Bad input ends with one line, "
           f"`{parser.prog}: error: FILE: KEY: REASON`, and exit code 2.", "",
           f"## `{parser.prog}`", "", parser.description or "", "", "```text", _usage(parser), "```", "",
           *_options_table(parser), "", "| command | what it does |", "|---|---|"]
    commands = subcommands(parser)
    out += [f"| [`{name}`](#{parser.prog}-{name}) | {text} |" for name, text, _ in commands]
    out.append("")
    for name, text, sub in commands:
        out += [f"## `{sub.prog}` {{#{parser.prog}-{name}}}", "", (text[:1].upper() + text[1:]).rstrip(".") + ".",
                "", "```text", _usage(sub), "```", "", *_options_table(sub), ""]
    return "\n".join(out).rstrip("\n") + "\n"


# --------------------------------------------------------------------------------------------------
# Sphinx roles in docstrings
# --------------------------------------------------------------------------------------------------

#: ``:func:`target``` and the other Python-domain roles, with an optional ``~`` (show the last part).
ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|data|attr|exc|obj|const):`(?P<target>[^`]+)`")


#: A citation of the model page in a docstring or a key's doc: ``docs/model.md#energy``.
MODEL_CITATION = re.compile(r"(?<![`/\w])docs/model\.md#(?P<anchor>[\w-]+)")


def link_model(text: str, model: str = "../model.md") -> str:
    """Citations of the model page as links (``model`` is its path from the page), checked by the strict build."""
    return MODEL_CITATION.sub(lambda m: f"[docs/model.md#{m['anchor']}]({model}#{m['anchor']})", text)


def _shown(target: str) -> str:
    target = target.strip()
    return target[1:].rsplit(".", 1)[-1] if target.startswith("~") else target


class SphinxRoles(griffe.Extension):
    """Sphinx roles in docstrings become code spans, linked where the site documents their target."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        todo = [pkg]
        while todo:
            obj = todo.pop()
            if obj.docstring is not None:
                obj.docstring.value = self._rewrite(obj, obj.docstring.value)
            todo += [m for m in obj.members.values() if not m.is_alias]

    @staticmethod
    def _rewrite(obj: griffe.Object, text: str) -> str:
        def link(m: re.Match) -> str:
            target = m.group("target").strip().lstrip("~")
            shown = _shown(m.group("target"))
            path = _resolve(obj, target)
            if path is None:
                return f"`{shown}`"
            # ``optional``: a target the site does not render stays plain code, without a warning.
            return f'<autoref identifier="{path}" optional><code>{shown}</code></autoref>'

        return _doctests(link_model(ROLE.sub(link, text)))


def _doctests(text: str) -> str:
    """Paragraphs of ``>>>`` examples as Python console blocks (Markdown would quote them thrice)."""
    paragraphs = text.split("\n\n")
    return "\n\n".join(f"```pycon\n{p.strip()}\n```" if p.lstrip().startswith(">>>") else p for p in paragraphs)


def _resolve(obj: griffe.Object, target: str) -> str | None:
    """The full path of ``target`` as seen from ``obj``'s docstring (its scope, then its parents'), or None."""
    if target.startswith("uavsim"):
        return target
    head, _, rest = target.partition(".")
    try:
        path = obj.resolve(head)
    except griffe.NameResolutionError:
        return None
    return f"{path}.{rest}" if rest else path


# --------------------------------------------------------------------------------------------------
# MkDocs hooks
# --------------------------------------------------------------------------------------------------

def generated_pages() -> dict[str, str]:
    """Every generated page: path under ``docs/`` -> Markdown."""
    from uavsim.cli import build_parser
    from uavsim.plugin.manager import default_registry
    from uavsim.scenario.reference import scenario_keys_markdown

    return {"reference/scenario-keys.md": link_model(scenario_keys_markdown(default_registry())),
            "reference/cli.md": cli_markdown(build_parser()), **api_pages()}


def on_page_markdown(markdown, page, config, files):
    """A page's :data:`POINTS_MARKER` becomes the table of the extension points (a page never copies it)."""
    return markdown.replace(POINTS_MARKER, points_markdown()) if POINTS_MARKER in markdown else markdown


def on_files(files, config):
    from mkdocs.structure.files import File

    for uri, text in generated_pages().items():
        if files.get_file_from_path(uri) is not None:
            raise ValueError(f"docs/{uri} is generated at build time: remove the file")
        files.append(File.generated(config, uri, content=text))
    return files

