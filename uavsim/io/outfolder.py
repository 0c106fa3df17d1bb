"""Reading an output folder of ``uavsim run`` or ``compare`` back (for ``plot`` and ``animate``).

Nothing in the folder is trusted: ``manifest.json`` is read only when it is
at most :data:`MAX_MANIFEST_BYTES` and nested at most
:data:`MAX_MANIFEST_DEPTH` deep (checked before it is parsed, see
:mod:`uavsim.io.untrusted`), and every key ``plot`` and ``animate`` use is
checked as ``run`` checks a scenario. Every refusal is a
:class:`ScenarioError`: ``FILE: KEY: REASON`` on one line.
"""

from __future__ import annotations

import os
from pathlib import Path

from uavsim.io.untrusted import UntrustedFile, read_json
from uavsim.plugin.errors import ScenarioError, show
from uavsim.scenario.schema import MAX_EVENTS, MAX_MODE, SCHEMA, recorded

CMDLINE = "<command line>"
#: The largest manifest read: it holds the resolved scenario (itself at most 1 MiB of TOML, with maps).
MAX_MANIFEST_BYTES = 64 << 20
#: The deepest nesting of a manifest: the scenario's own limit (16) and a few levels around it.
MAX_MANIFEST_DEPTH = 32
#: The most modes a manifest lists (a comparison runs each of them).
MAX_MODES = 1000
#: The scenario keys plot and animate use, checked against the schema's own ranges.
_SCENARIO_KEYS = ("name", "seed", "runs", "episodes", "steps", "world.grid", "world.regions", "uav.count")


def _schema_key(dotted: str):
    node = SCHEMA
    for part in dotted.split("."):
        node = node[part]
    return node


def _get(s: dict, dotted: str):
    node = s
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(dotted)
        node = node[part]
    return node


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_scenario(path: str, raw: dict) -> None:
    """The keys plot and animate read, in the manifest's scenario as JSON holds it (before it becomes a typed
    scenario: :func:`uavsim.scenario.schema.recorded`)."""
    kinds = {"name": str, "seed": int, "runs": int, "episodes": int, "steps": int, "uav.count": int}
    for dotted in _SCENARIO_KEYS:
        key = f"scenario.{dotted}"
        try:
            value = _get(raw, dotted)
        except KeyError:
            raise ScenarioError(path, key, "missing") from None
        if dotted in ("world.grid", "world.regions"):
            ok = isinstance(value, list) and len(value) == 2 and all(_is_int(v) for v in value)
            want = "a list of two integers"
        else:
            ok = isinstance(value, kinds[dotted]) and (kinds[dotted] is str or _is_int(value))
            want = "a string" if kinds[dotted] is str else "an integer"
        if not ok:
            raise ScenarioError(path, key, f"must be {want}, got {show(value)}")
        reason = _schema_key(dotted).problem(value)
        if reason is None and dotted == "world.regions" and min(value) < 1:
            reason = f"must be >= 1, got {show(value)}"
        if reason:
            raise ScenarioError(path, key, reason)
    (l1, l2), (mx, my) = raw["world"]["grid"], raw["world"]["regions"]
    if l1 % mx or l2 % my:
        raise ScenarioError(path, "scenario.world.regions", f"a {l1}x{l2} grid cannot be cut into {mx}x{my} "
                            "equal regions")
    if raw["episodes"] * raw["steps"] > 2**40:
        raise ScenarioError(path, "scenario.steps", "episodes x steps exceeds 2^40 slots")
    events = raw.get("events", [])
    if not isinstance(events, list) or len(events) > MAX_EVENTS or \
            not all(isinstance(ev, dict) and isinstance(ev.get("kind"), str) for ev in events):
        raise ScenarioError(path, "scenario.events", f"must be a list of at most {MAX_EVENTS} event tables, each "
                            "with a kind")


def read_manifest(folder) -> dict:
    """The manifest of a finished ``run`` or ``compare`` in ``folder``, every key plot and animate use checked."""
    folder = Path(folder)
    path = folder / "manifest.json"
    try:
        if not folder.is_dir():
            raise ScenarioError(str(folder), "", "not a folder")
        found = path.is_file()
    except OSError as exc:  # a folder on the way without search permission: not "missing"
        raise ScenarioError(str(folder), "", f"unreadable ({exc.strerror or exc})") from None
    if not found:
        raise ScenarioError(str(folder), "manifest.json", "missing: not an output folder of `uavsim run` or `compare`")
    try:
        manifest = read_json(path, MAX_MANIFEST_BYTES, MAX_MANIFEST_DEPTH)
    except UntrustedFile as exc:
        raise ScenarioError(str(path), "", f"unreadable manifest ({exc})") from None
    except OSError as exc:
        raise ScenarioError(str(path), "", f"unreadable manifest ({exc.strerror or exc})") from None
    where = str(path)
    if not isinstance(manifest, dict) or manifest.get("command") not in ("run", "compare") \
            or not isinstance(manifest.get("scenario"), dict):
        raise ScenarioError(where, "command", "not the manifest of `uavsim run` or `compare`")
    if manifest.get("complete") is not True:
        raise ScenarioError(where, "complete", "the command did not finish, so its files are not written: "
                            "finish it with `uavsim run` (or `compare`) --resume")
    modes = manifest.get("modes")
    if not isinstance(modes, list) or not 1 <= len(modes) <= MAX_MODES or \
            not all(isinstance(m, dict) and "mode" in m for m in modes):
        raise ScenarioError(where, "modes", f"must be a list of 1 to {MAX_MODES} objects with a mode each, got "
                            f"{show(modes)}")
    for i, m in enumerate(modes):
        label = m["mode"]
        if not (isinstance(label, str) and 0 < len(label) <= 200) and not (_is_int(label) and 0 <= label <= MAX_MODE):
            raise ScenarioError(where, f"modes[{i}].mode", f"must be a mode label, got {show(label)}")
    labels = mode_labels(manifest)
    if len(set(labels)) != len(labels):
        raise ScenarioError(where, "modes", f"lists mode {next(x for x in labels if labels.count(x) > 1)} twice")
    outputs = manifest.get("outputs")
    if not isinstance(outputs, list) or len(outputs) > 10_000 or not all(isinstance(o, str) for o in outputs):
        raise ScenarioError(where, "outputs", f"must be a list of file names, got {show(outputs)}")
    _check_scenario(where, manifest["scenario"])
    try:
        manifest["scenario"] = recorded(manifest["scenario"])
    except ValueError as exc:  # a [plugin.NAME] or key that cannot be an attribute
        raise ScenarioError(where, "scenario", str(exc)) from None
    return manifest


def mode_labels(manifest: dict) -> list[str]:
    """The labels of the modes a checked manifest lists, in its order."""
    return [str(m["mode"]) for m in manifest["modes"]]


def _probe(folder: Path) -> None:
    """Refuse, with the system's reason, a folder in which no file can be created (read-only, no permission)."""
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".uavsim-probe-"):
            pass
    except OSError as exc:
        raise ScenarioError(CMDLINE, "--out", f"cannot write in {show(str(folder), 200)} "
                            f"({exc.strerror or exc})") from None


def _kind(path: Path) -> str | None:
    """``"folder"``, ``"file"`` (anything else) or None (nothing there) at ``path``; a path that cannot even be
    looked at (a folder on the way without search permission, ``chmod 666``) is refused with the system's reason,
    not taken as absent."""
    import errno
    import stat

    try:
        return "folder" if stat.S_ISDIR(os.stat(path).st_mode) else "file"
    except OSError as exc:
        if exc.errno in (errno.ENOENT, errno.ENOTDIR):
            return None
        raise ScenarioError(CMDLINE, "--out", f"cannot reach {show(str(path), 200)} ({exc.strerror or exc})") from None


def check_out_folder(target: Path) -> None:
    """``--out`` of ``plot``: a folder (made later, once everything is read) where files can be written."""
    target = Path(target)
    if _kind(target) == "file":
        raise ScenarioError(CMDLINE, "--out", f"{show(str(target), 200)} exists and is not a folder")
    probe = next((p for p in [target, *target.parents] if _kind(p) is not None), Path("."))
    if _kind(probe) != "folder":
        raise ScenarioError(CMDLINE, "--out", f"{show(str(probe), 200)} is not a folder")
    _probe(probe)


def check_out_file(path: Path) -> None:
    """``--out`` of ``animate``: a file that can be written (it is replaced whole, atomically)."""
    path = Path(path)
    if _kind(path) == "folder":
        raise ScenarioError(CMDLINE, "--out", f"{show(str(path), 200)} is a folder; give a file name")
    if _kind(path.parent) != "folder":
        raise ScenarioError(CMDLINE, "--out", f"no folder {show(str(path.parent), 200)}")
    _probe(path.parent)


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
