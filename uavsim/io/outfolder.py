"""Reading an output folder of ``uavsim run`` or ``compare`` back (for ``plot`` and ``animate``).

Every refusal is a :class:`ScenarioError`: ``FILE: KEY: REASON`` on one line.
"""

from __future__ import annotations

import json
from pathlib import Path

from uavsim.plugin.params import ScenarioError

CMDLINE = "<command line>"


def read_manifest(folder) -> dict:
    """The manifest of a finished ``run`` or ``compare`` in ``folder``."""
    folder = Path(folder)
    path = folder / "manifest.json"
    if not folder.is_dir():
        raise ScenarioError(str(folder), "", "not a folder")
    if not path.is_file():
        raise ScenarioError(str(folder), "manifest.json", "missing: not an output folder of `uavsim run` or `compare`")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ScenarioError(str(path), "", f"unreadable manifest ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("command") not in ("run", "compare") \
            or not isinstance(manifest.get("scenario"), dict):
        raise ScenarioError(str(path), "command", "not the manifest of `uavsim run` or `compare`")
    if not manifest.get("complete"):
        raise ScenarioError(str(path), "complete", "the command did not finish, so its files are not written: "
                            "finish it with --resume")
    return manifest


def episode_range(text: str | None, episodes: int) -> tuple[int, int]:
    """``A:B`` (episodes A to B-1, counted from 0 as in episodes.csv), ``A`` or ``None`` (all)."""
    if text is None:
        return 0, episodes
    a, colon, b = text.partition(":")
    try:
        lo = int(a) if a.strip() else 0
        hi = (int(b) if b.strip() else episodes) if colon else lo + 1
    except ValueError:
        raise ScenarioError(CMDLINE, "--episodes", f"expected A:B (episodes from 0), got {text!r}") from None
    if not 0 <= lo < hi <= episodes:
        raise ScenarioError(CMDLINE, "--episodes", f"{text!r} is outside the folder's episodes 0:{episodes}")
    return lo, hi
