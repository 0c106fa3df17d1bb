"""The fenced code blocks of the README and the docs pages, and the runner that executes one page's.

The rules (tests/docs/test_docs.py holds the tests):

- ```` ```sh ```` (or ``bash``, ``shell``) blocks run in bash with ``set -e -o pipefail``, the virtual
  environment first on PATH, in a fresh temporary folder that holds copies of the checkout's
  ``scenarios/`` and ``examples/``; every block of a page runs in that folder, in page order. A command
  that is meant to fail says so (``uavsim validate bad.toml || test $? -eq 2``).
- ```` ```python ```` blocks run in order in one namespace per page, in the same folder.
- A block with a title (```` ```toml title="fire.toml" ````) is a file: it is written into the folder
  (which is on ``sys.path`` and ``PYTHONPATH``), not run.
- ```` ```text ```` blocks, and blocks of any other language without a title, are shown, not run. A fence
  without a language is refused: whether it is a command or an output must be said.
- ``<!-- docs-test: slow -->`` on the line before a fence: the block runs only in the full suite.
  ``<!-- docs-test: slow, needs stable_baselines3 torch -->``: also only where those modules import (an
  optional extra's library); where one is missing the block is not run and the page's test warns,
  naming the block and the module, as ``tests/training/test_recipes.py`` skips.
- Set-up commands (``python3 -m venv``, ``. .venv/bin/activate``, ``pip install``, ``git clone`` and the
  ``cd`` into the clone) and test commands (``pytest``) are not run, alone or in a ``&&`` chain (the rest
  of the chain runs): the README's are checked against ``.ci/run``, which runs them.

``python tests/docs/docs_blocks.py PLAN.json`` runs one page's plan (written by the test) in a process of its
own, so that a page's ``cd``, imports and ``sys.path`` never reach the test session.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path

FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^`]*)$")
SLOW = "<!-- docs-test: slow -->"
#: ``<!-- docs-test: OPTION, OPTION -->``: ``slow``, ``needs MODULE ...``
MARK = re.compile(r"^<!-- docs-test: (?P<options>.*?) -->$")
SHELL = {"sh", "bash", "shell"}
PYTHON = {"python", "py", "python3"}
#: A block may take this long (a generous limit that only stops a hung command, not a clock race).
BLOCK_TIMEOUT_S = 20 * 60


@dataclass
class Block:
    """One fenced block: where it opens (1-based line), its language and title, its text."""

    line: int
    lang: str
    title: str | None
    text: str
    slow: bool
    needs: tuple[str, ...] = ()

    def missing(self) -> list[str]:
        """The modules of ``needs`` that do not import here."""
        return [m for m in self.needs if importlib.util.find_spec(m) is None]

    @property
    def kind(self) -> str:
        """``file``, ``sh``, ``python`` or ``shown``."""
        if self.title:
            return "file"
        if self.lang in SHELL:
            return "sh"
        if self.lang in PYTHON:
            return "python"
        return "shown"


def parse(text: str, source: str = "<page>") -> list[Block]:
    """Every fenced block of a Markdown page; ValueError for an unclosed fence or one without a language."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, info = m.group("indent"), m.group("fence"), m.group("info").strip()
        close = re.compile(rf"^[ \t]*{re.escape(fence[0])}{{{len(fence)},}}[ \t]*$")
        j = i + 1
        while j < len(lines) and not close.match(lines[j]):
            j += 1
        if j == len(lines):
            raise ValueError(f"{source}:{i + 1}: the fence is never closed")
        lang = re.split(r"[\s{}]", info.lstrip("{").lstrip("."), maxsplit=1)[0].lower() if info else ""
        if not lang:
            raise ValueError(f"{source}:{i + 1}: a fence needs a language (sh, python, text, toml, ...)")
        title = re.search(r'title="([^"]*)"', info)
        body = [ln[len(indent):] if ln.startswith(indent) else ln.lstrip() for ln in lines[i + 1:j]]
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        slow, needs = _marks(lines[k].strip() if k >= 0 else "", source, k + 1)
        out.append(Block(i + 1, lang, title.group(1) if title else None, "\n".join(body) + "\n", slow, needs))
        i = j + 1
    return out


def _marks(line: str, source: str, number: int) -> tuple[bool, tuple[str, ...]]:
    """``(slow, needs)`` of a ``<!-- docs-test: ... -->`` line; ValueError for an option it does not know."""
    m = MARK.match(line)
    if not m:
        return False, ()
    slow, needs = False, ()
    for option in (o.strip() for o in m.group("options").split(",")):
        words = option.split()
        if words == ["slow"]:
            slow = True
        elif len(words) > 1 and words[0] == "needs":
            needs = tuple(words[1:])
        else:
            raise ValueError(f"{source}:{number}: unknown docs-test option {option!r} (slow, needs MODULE ...)")
    if needs and not slow:
        raise ValueError(f"{source}:{number}: a block that needs an optional library is slow too")
    return slow, needs


# --------------------------------------------------------------------------------------------------
# Set-up and test commands
# --------------------------------------------------------------------------------------------------

def logical_lines(text: str) -> list[tuple[int, str]]:
    """``[(offset of its first line, command line)]``, with backslash continuations joined."""
    out, start, parts = [], None, []
    for k, ln in enumerate(text.splitlines()):
        if start is None:
            start = k
        if ln.rstrip().endswith("\\"):
            parts.append(ln.rstrip()[:-1])
            continue
        parts.append(ln)
        out.append((start, " ".join(p.strip() for p in parts).strip()))
        start, parts = None, []
    if parts:
        out.append((start, " ".join(p.strip() for p in parts).strip()))
    return out


def _words(command: str) -> list[str]:
    try:
        return shlex.split(command, comments=True)
    except ValueError:
        return command.split()


def setup_kind(command: str, cloned: bool = False) -> str | None:
    """``setup`` or ``test`` for a command the docs test does not run, else None."""
    w = _words(command)
    if not w:
        return None
    if w[0] in ("python", "python3") and w[1:3] == ["-m", "venv"]:
        return "setup"
    if w[0] in (".", "source") and len(w) == 2 and w[1].endswith("bin/activate"):
        return "setup"
    if w[:2] == ["pip", "install"] or (w[0] in ("python", "python3") and w[1:4] == ["-m", "pip", "install"]):
        return "setup"
    if w[:2] == ["git", "clone"] or (cloned and w[0] == "cd"):
        return "setup"
    if w[0] == "pytest" or (w[0] in ("python", "python3") and w[1:3] == ["-m", "pytest"]):
        return "test"
    return None


def split_and(command: str) -> list[str]:
    """``a && b; c`` -> ``["a", "b", "c"]`` (quotes respected)."""
    parts, current, quote = [], "", None
    k = 0
    while k < len(command):
        c = command[k]
        if quote:
            quote = None if c == quote else quote
            current += c
        elif c in "'\"":
            quote = c
            current += c
        elif command.startswith("&&", k) or c == ";":
            parts.append(current.strip())
            current = ""
            k += 2 if c == "&" else 1
            continue
        else:
            current += c
        k += 1
    parts.append(current.strip())
    return [p for p in parts if p]


def without_setup(text: str) -> str:
    """A shell block's text with its set-up and test commands taken out, line numbers kept.

    A line of set-up commands becomes the no-op ``:``; in a chain that mixes them with others
    (``pip install -e . && uavsim compare``) only the others stay.
    """
    lines, cloned = text.splitlines(), False
    for offset, command in logical_lines(text):
        parts = split_and(command)
        kinds = [setup_kind(part, cloned) for part in parts]
        cloned = cloned or any(_words(part)[:2] == ["git", "clone"] for part in parts)
        if not any(kinds):
            continue
        keep = [part for part, kind in zip(parts, kinds) if not kind]
        end = offset
        while lines[end].rstrip().endswith("\\") and end + 1 < len(lines):
            end += 1
        lines[offset] = " && ".join(keep) or ":"
        for k in range(offset + 1, end + 1):
            lines[k] = ":"
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------
# The runner (in a process of its own)
# --------------------------------------------------------------------------------------------------

@dataclass
class Step:
    """What the runner does with one block: ``file``, ``sh`` or ``python``."""

    kind: str
    line: int
    text: str
    title: str | None = None


def plan(blocks: list[Block], run_slow: bool) -> list[Step]:
    """The steps of a page: files to write, shell scripts and Python to run, in page order."""
    steps = []
    for b in blocks:
        if b.kind == "shown" or (b.slow and not run_slow) or b.missing():
            continue
        if b.kind == "sh":
            lines = without_setup(b.text).splitlines()
            if all(ln.strip() in ("", ":") or ln.lstrip().startswith("#") for ln in lines):
                continue
            steps.append(Step("sh", b.line, "\n".join(lines) + "\n"))
        else:
            steps.append(Step(b.kind, b.line, b.text, b.title))
    return steps


SH_PRELUDE = ("set -e -o pipefail\n"
              "trap 'echo \"docs-test: line $((LINENO + OFFSET)): exit $?: $BASH_COMMAND\" >&2' ERR\n")


class BlockTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise BlockTimeout(f"still running after {BLOCK_TIMEOUT_S} s")


def run(page: str, workdir: Path, steps: list[Step]) -> int:
    """Run ``steps`` of ``page`` in ``workdir``; 0, or 1 after one message naming the page and line."""
    os.chdir(workdir)
    sys.path.insert(0, str(workdir))
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(workdir), env.get("PYTHONPATH", "")) if p)
    env["MPLBACKEND"] = "Agg"
    os.environ.update({"MPLBACKEND": "Agg"})
    namespace: dict = {"__name__": "__main__"}
    signal.signal(signal.SIGALRM, _alarm)
    for step in steps:
        if step.kind == "file":
            target = (workdir / step.title).resolve()
            if workdir.resolve() not in target.parents:
                print(f"{page}:{step.line}: the title {step.title!r} names a file outside the page's folder",
                      file=sys.stderr)
                return 1
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(step.text, encoding="utf-8")
        elif step.kind == "sh":
            # The block's first line is page line step.line + 1; the prelude holds two lines.
            script = SH_PRELUDE.replace("OFFSET", str(step.line - 2)) + step.text
            try:
                done = subprocess.run(["bash", "-c", script], cwd=workdir, env=env, capture_output=True,
                                      text=True, timeout=BLOCK_TIMEOUT_S, stdin=subprocess.DEVNULL)
            except subprocess.TimeoutExpired:
                print(f"{page}:{step.line}: sh block still running after {BLOCK_TIMEOUT_S} s", file=sys.stderr)
                return 1
            if done.returncode != 0:
                where = re.findall(r"docs-test: line (\d+)", done.stderr)
                line = where[-1] if where else step.line
                print(f"{page}:{line}: sh block of line {step.line} failed (exit {done.returncode})\n"
                      f"--- stdout ---\n{done.stdout[-4000:]}\n--- stderr ---\n{done.stderr[-4000:]}",
                      file=sys.stderr)
                return 1
        else:
            # Padded so that a traceback's line numbers are the page's.
            code = compile("\n" * step.line + step.text, page, "exec")
            signal.alarm(BLOCK_TIMEOUT_S)
            try:
                exec(code, namespace)
            except BaseException:
                print(f"{page}:{step.line}: python block failed\n{traceback.format_exc()[-6000:]}", file=sys.stderr)
                return 1
            finally:
                signal.alarm(0)
    return 0


def write_plan(path: Path, page: str, workdir: Path, steps: list[Step]) -> None:
    path.write_text(json.dumps({"page": page, "workdir": str(workdir), "steps": [asdict(s) for s in steps]}))


if __name__ == "__main__":
    spec = json.loads(Path(sys.argv[1]).read_text())
    sys.exit(run(spec["page"], Path(spec["workdir"]), [Step(**s) for s in spec["steps"]]))
