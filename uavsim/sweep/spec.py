"""The points of a sweep: axes from a sweep file and ``--sweep``, every point checked before anything runs.

An axis is a scenario key (any dotted key ``--set`` accepts) with a list of
values, or a group of keys whose lists vary together (zipped). The axes form a
grid: a point is one value of every axis, in the order the axes were given
(the last one varies fastest). A sweep file (TOML) holds::

    scenario = "../scenarios/default.toml"   # the base scenario, relative to this file (optional)
    modes = [0, 4]                           # optional; --modes replaces it
    runs = 2                                 # optional, as are seed, and any key in [base]
    [base]                                   # fixed overrides of every point, as --set
    episodes = 3
    [axes]                                   # one list of values per key: a grid
    "learning.epsilon" = [0.05, 0.2]
    [[zip]]                                  # keys whose lists vary together: one axis of the grid
    "learning.alpha" = [0.1, 0.2]
    "learning.gamma" = [0.9, 0.8]

Each point is opened as a session exactly as ``uavsim run`` opens a scenario
with those ``--set`` overrides, so every check of the scenario applies to every
point, and a point's runs are exactly those of ``uavsim run`` at that point.
"""

from __future__ import annotations

import difflib
import itertools
from dataclasses import dataclass, field
from pathlib import Path

from uavsim.api import CMDLINE, Session, build_check, mode_scenarios, open_session
from uavsim.engine import interrupt
from uavsim.plugin.errors import ScenarioError, show
from uavsim.scenario.schema import apply_overrides, deep_update, nest, parse_value, read_toml

#: The keys of a sweep file.
FILE_KEYS = ("scenario", "modes", "runs", "seed", "base", "axes", "zip")
#: The most points a sweep may have unless ``--max-points`` says more: every point is opened and checked
#: before anything runs (a few milliseconds each), and each is at least one unit of work.
MAX_POINTS = 10_000


@dataclass(frozen=True)
class Axis:
    """One axis of the grid: a key, or zipped keys, with their values (``values[i]`` holds one per key)."""

    keys: tuple[str, ...]
    values: tuple[tuple, ...]
    source: str  # the sweep file or <command line>
    where: str  # how messages name it: ``axes.KEY``, ``zip[0]`` or ``KEY`` (--sweep)

    def label(self, key: str) -> str:
        if self.source == CMDLINE:
            return key
        return f"axes.{key}" if self.where == "axes" else f"{self.where}.{key}"


@dataclass
class Point:
    """One point of the grid: the swept keys' values as the resolved scenario holds them, and its session."""

    index: int
    values: dict
    session: Session


@dataclass
class Sweep:
    """A checked sweep, ready to run."""

    source: str  # the sweep file, or <command line>
    scenario: str | None  # the base scenario file (None: the embedded default)
    modes: list[int]
    plugins: list[str]
    axes: list[Axis]
    points: list[Point] = field(default_factory=list)
    overrides: dict = field(default_factory=dict)  # the fixed overrides of every point (file, then command line)

    @property
    def keys(self) -> list[str]:
        """Every swept key, in axis order: the dataset's extra columns."""
        return [k for axis in self.axes for k in axis.keys]

    def identity(self) -> dict:
        """What must not change between an interrupted sweep and its ``--resume`` (the points as checksums)."""
        return {"command": "sweep", "keys": self.keys, "modes": self.modes, "points": len(self.points),
                "values_sha256": _digest([[p.values[k] for k in self.keys] for p in self.points]),
                "scenarios_sha256": _digest([p.session.scenario.to_dict() for p in self.points])}


def _digest(obj) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode("utf-8")).hexdigest()


def axis_option(text: str) -> tuple[str, list]:
    """``--sweep KEY=V1,V2,...``: the key and its values (each read as TOML, else as a plain string)."""
    key, eq, rest = text.partition("=")
    key = key.strip()
    if any(c in text for c in "\r\n"):
        raise ScenarioError(CMDLINE, "--sweep", "an axis must be on one line")
    if not eq or not key:
        raise ScenarioError(CMDLINE, "--sweep", f"expected KEY=V1,V2,..., got {text[:60]!r}")
    if not all(part.strip() for part in key.split(".")):
        raise ScenarioError(CMDLINE, "--sweep", f"{key[:60]!r} is not a dotted key like learning.epsilon")
    rest = rest.strip()
    if not rest:
        return key, []
    values = parse_value(f"[{rest}]", key)  # 0.05,0.2 and [9, 9],[18, 18] are TOML arrays
    if isinstance(values, list):
        return key, values
    return key, [parse_value(v.strip(), key) for v in rest.split(",")]  # random,max-residual-energy


def _flat(table, prefix: str, source: str, where: str) -> list[tuple[str, list]]:
    """The (dotted key, values) leaves of an ``[axes]`` or ``[[zip]]`` table."""
    out = []
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out += _flat(v, key + ".", source, where)
        elif not isinstance(v, list):
            raise ScenarioError(source, f"{where}.{key}", f"must be a list of values, got {type(v).__name__} {show(v)}")
        else:
            out.append((key, v))
    return out


def _read_file(path: str) -> dict:
    doc = read_toml(path)
    for k in doc:
        if k not in FILE_KEYS:
            near = difflib.get_close_matches(k, FILE_KEYS, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else f" (valid: {', '.join(FILE_KEYS)})"
            raise ScenarioError(path, k, f"unknown key{hint}")
    for k, kind in (("base", dict), ("axes", dict), ("zip", list), ("modes", list), ("scenario", str)):
        if k in doc and not isinstance(doc[k], kind):
            what = {dict: "a table", list: "a list", str: "a file name"}[kind]
            raise ScenarioError(path, k, f"must be {what}, got {type(doc[k]).__name__} {show(doc[k])}")
    for g, group in enumerate(doc.get("zip", [])):
        if not isinstance(group, dict):
            raise ScenarioError(path, f"zip[{g}]", f"must be a table of keys ([[zip]]), got {show(group)}")
    return doc


def _axes(doc: dict, path: str, options: list[str], grid: dict | None) -> list[Axis]:
    axes = [Axis((k,), tuple((v,) for v in values), path, "axes") for k, values in _flat(doc.get("axes", {}), "",
                                                                                           path, "axes")]
    for g, group in enumerate(doc.get("zip", [])):
        where = f"zip[{g}]"
        leaves = _flat(group, "", path, where)
        if not leaves:
            raise ScenarioError(path, where, "empty: give two or more keys that vary together")
        lengths = {len(v) for _, v in leaves}
        if len(lengths) > 1:
            raise ScenarioError(path, where, "zipped axes of unequal length ("
                                + ", ".join(f"{k} has {len(v)}" for k, v in leaves) + ")")
        axes.append(Axis(tuple(k for k, _ in leaves), tuple(zip(*(v for _, v in leaves))), path, where))
    for text in options:
        key, values = axis_option(text)
        axes.append(Axis((key,), tuple((v,) for v in values), CMDLINE, key))
    if grid is not None and not isinstance(grid, dict):
        raise ScenarioError(CMDLINE, "axes", f"must be a dict of dotted keys to lists of values, got "
                            f"{type(grid).__name__} {show(grid)}")
    for key, values in (grid or {}).items():  # from Python: values as they are, but a list of them
        if not isinstance(values, (list, tuple)):
            raise ScenarioError(CMDLINE, str(key), f"must be a list of values, got {type(values).__name__} "
                                f"{show(values)}")
        axes.append(Axis((key,), tuple((v,) for v in values), CMDLINE, key))
    return axes


def count_points(axes: list[Axis], limit: int | None) -> int:
    """The grid's size from the axes' lengths, refused above ``limit`` before any point is built."""
    total = 1
    for axis in axes:
        total *= len(axis.values)
    if limit is not None and total > limit:
        sizes = " x ".join(str(len(a.values)) for a in axes)
        raise ScenarioError(next((a.source for a in axes if a.source != CMDLINE), CMDLINE), "points",
                            f"{sizes} = {total} points, more than the {limit} allowed; give fewer values, or "
                            "--max-points N (each point is checked before anything runs)")
    return total


def _holds(table: dict, dotted: str) -> bool:
    """Whether the nested ``table`` sets ``dotted`` (``plugin.wildfire.ignitions``; a plugin's name may hold dots)."""
    for key, value in table.items():
        if dotted == key:
            return True
        if isinstance(value, dict) and dotted.startswith(key + ".") and _holds(value, dotted[len(key) + 1:]):
            return True
    return False


def _blame(exc: ScenarioError, axes: list[Axis], doc: dict, source: str, where: str) -> tuple[str, str]:
    """Where a point's refused value came from: the axis that holds the key named, else (a check of the
    overrides) the sweep, else [base], else the scenario file itself."""
    for axis in axes:
        for k in axis.keys:
            if exc.key == k or exc.key.startswith(k + "."):
                return axis.source, axis.label(k)
    if exc.source == CMDLINE:
        return where, exc.key
    if _holds(doc.get("base", {}), exc.key):
        return source, f"base.{exc.key}"
    return exc.source, exc.key


def _value_at(s, dotted: str):
    """The value of a swept dotted key in resolved scenario ``s``, plain (lists), as the dataset's columns hold it."""
    node = s.to_dict()
    for part in dotted.split("."):
        node = node[part]
    return node


def _check_keys(axes: list[Axis]) -> None:
    seen: dict[str, Axis] = {}
    for axis in axes:
        for key in axis.keys:
            if key == "mode":
                raise ScenarioError(axis.source, axis.label(key), "modes are swept with --modes (or modes = [...] "
                                    "in the sweep file), not as an axis")
            for other in seen:
                if key == other or key.startswith(other + ".") or other.startswith(key + "."):
                    why = "is swept twice" if key == other else f"overlaps the axis {other}"
                    raise ScenarioError(axis.source, axis.label(key), f"{why}: each key may be on one axis only")
            seen[key] = axis
        if not axis.values:
            raise ScenarioError(axis.source, axis.label(axis.keys[0]) if len(axis.keys) == 1 else axis.where,
                                "empty axis: give at least one value")


def _check_values(axis: Axis, sess: Session) -> None:
    """Each value of ``axis`` alone on the fixed scenario: its type and range (combinations are checked per point)."""
    for values in axis.values:
        overrides: dict = {}
        for key, v in zip(axis.keys, values):
            deep_update(overrides, nest(key, v))
        try:
            apply_overrides(sess.scenario, overrides, registry=sess.registry)
        except ScenarioError as exc:
            mine = [k for k in axis.keys if exc.key == k or exc.key.startswith(k + ".") or exc.key.startswith(k + "[")]
            if mine:
                raise ScenarioError(axis.source, axis.label(mine[0]), exc.reason) from None


def _check_distinct(axis: Axis, resolved: dict[int, tuple]) -> None:
    """Refuse an axis that gives a value twice (as the scenario reads it: 1 and 1.0 are one value)."""
    seen = []
    for i in range(len(axis.values)):
        if resolved[i] in seen:
            r = resolved[i]
            name = axis.label(axis.keys[0]) if len(axis.keys) == 1 else axis.where
            raise ScenarioError(axis.source, name, f"the value {show(r[0] if len(r) == 1 else list(r))} is given twice")
        seen.append(resolved[i])


def build(sweep_file: str | None = None, options: list[str] = (), scenario: str | None = None,
          modes: list[int] | None = None, overrides: dict | None = None, plugins: list[str] = (),
          memory_limit: int | None = None, grid: dict | None = None, max_points: int | None = MAX_POINTS) -> Sweep:
    """Read and check a sweep: the file (optional), ``--sweep`` options, the common overrides; every point.

    ``grid`` maps more keys to lists of values (from Python). ``overrides`` are
    the command line's (``--runs``, ``--set``, ...); they replace the file's
    ``[base]``, ``runs`` and ``seed``. ``max_points`` caps the grid (None: no
    cap), counted from the axes' lengths before any point is built. Raises
    :class:`ScenarioError` on the first problem, before anything runs.
    """
    doc = _read_file(sweep_file) if sweep_file is not None else {}
    source = str(sweep_file) if sweep_file is not None else CMDLINE
    if scenario is None and "scenario" in doc:
        scenario = str(Path(sweep_file).parent / doc["scenario"])
        try:
            missing = None if Path(scenario).is_file() else "is a directory" if Path(scenario).is_dir() else \
                "no such file" if not Path(scenario).exists() else "not a regular file"
        except (OSError, ValueError):  # a name the system cannot look up (a NUL byte, too long)
            missing = "not a file name"
        if missing:
            raise ScenarioError(source, "scenario", f"{show(scenario, 300)}: {missing}, not a scenario file"
                                if missing != "no such file" else f"{show(scenario, 300)}: no such file")
    base: dict = {}
    for k in ("runs", "seed"):
        if k in doc:
            base[k] = doc[k]
    deep_update(base, doc.get("base", {}))
    file_modes = doc.get("modes")
    if file_modes is not None and not file_modes:
        raise ScenarioError(source, "modes", "empty: list at least one mode, or leave modes out (the scenario's mode)")
    if modes is not None and not list(modes):
        raise ScenarioError(CMDLINE, "--modes", "empty: give at least one mode")
    try:
        open_session(scenario, base, plugins)
    except ScenarioError as exc:
        # A check across keys names the scenario (its source) even when the sweep file's [base] gave the value.
        if exc.source != CMDLINE and not _holds(doc.get("base", {}), exc.key):
            raise
        key = exc.key if exc.key in ("runs", "seed") and exc.key not in doc.get("base", {}) else f"base.{exc.key}"
        raise ScenarioError(source, key, exc.reason) from None
    fixed = deep_update(base, overrides or {})
    if modes is None and file_modes is not None:
        try:
            fixed_sess = open_session(scenario, fixed, plugins, modes=file_modes)
        except ScenarioError as exc:
            if exc.key != "--modes":
                raise
            raise ScenarioError(source, "modes", exc.reason) from None
        modes = file_modes
    else:
        fixed_sess = open_session(scenario, fixed, plugins, modes=modes)
    if modes is None:
        modes = [fixed_sess.scenario.mode]
    # What one point costs this process while the sweep runs (its session and its modes' scenarios), measured on
    # the fixed scenario: the grid's points are counted against it before any is built.
    per_point = point_bytes(scenario, fixed, plugins, modes)
    axes = _axes(doc, source, list(options), grid)
    if not axes and sweep_file is not None:
        raise ScenarioError(source, "axes", 'no axis: give [axes] "KEY" = [V1, V2, ...], a [[zip]] of keys, or '
                            "--sweep KEY=V1,V2,...")
    if not axes:
        raise ScenarioError(CMDLINE, "--sweep", "no axis: give --sweep KEY=V1,V2,... or [axes] in a sweep file")
    _check_keys(axes)
    total = count_points(axes, max_points)
    from uavsim.scenario.budget import check, default_limit

    limit = memory_limit if memory_limit is not None else default_limit()
    check_point_list(axes, total, per_point, limit)
    for axis in axes:
        _check_values(axis, fixed_sess)
    resolved: list[dict[int, tuple]] = [{} for _ in axes]
    sweep = Sweep(source, scenario, list(modes), list(plugins), axes, overrides=fixed)
    where = next((a.source for a in axes if a.source != CMDLINE), CMDLINE)
    modes_at = (source, "modes") if file_modes is not None and modes == file_modes else (CMDLINE, "--modes")
    for index, combo in enumerate(itertools.product(*(range(len(a.values)) for a in axes))):
        interrupt.check()  # a stop while thousands of points are checked is taken at once, not after the last
        point: dict = {}
        for axis, i in zip(axes, combo):
            for key, raw in zip(axis.keys, axis.values[i]):
                deep_update(point, nest(key, raw))
        try:
            sess = open_session(scenario, deep_update(_copy(fixed), point), plugins, modes=modes)
            check(sess.scenario, sess.source, limit, len(modes))
            build_agents(sess, modes)
        except ScenarioError as exc:
            at = ", ".join(f"{k}={show(v)}" for axis, i in zip(axes, combo) for k, v in zip(axis.keys, axis.values[i]))
            src, key = _blame(exc, axes, doc, source, where)
            reason = exc.reason
            if src == UNNAMED and not _holds(overrides or {}, exc.key):
                # A strategy refused what no input of the sweep names (mode 6 with no policy registered): its modes.
                src, key = modes_at
                reason = f"mode {exc.mode}: {exc.key}: {exc.refused.reason}" if isinstance(exc, ModeRefused) \
                    else f"{exc.key}: {reason}"
            elif src == UNNAMED:
                src = CMDLINE
            raise ScenarioError(src, key, f"{reason} (at point {index + 1} of {total}: {at})") from None
        given = {}  # the swept values as the resolved scenario holds them (1 -> 1.0 for a float key)
        for axis, i, seen in zip(axes, combo, resolved):
            seen[i] = tuple(_value_at(sess.scenario, k) for k in axis.keys)
            given.update(zip(axis.keys, seen[i]))
        sweep.points.append(Point(index, given, sess))
    for axis, seen in zip(axes, resolved):
        _check_distinct(axis, seen)
    return sweep


def point_bytes(scenario, fixed: dict, plugins, modes) -> int:
    """Bytes this process holds for one point of the sweep: its session (plugin manager, registry, resolved
    scenario, each mode's strategies) and its modes' scenarios, measured on one opened on the fixed overrides
    and checked as every point is."""
    import gc
    import tracemalloc

    def one_point():
        sess = open_session(scenario, _copy(fixed), plugins, modes=modes)
        try:
            build_agents(sess, modes)
        except ScenarioError:
            pass  # refused here, it may not be at the points (an axis names the policy): each point says
        return sess, mode_scenarios(sess, modes)

    one_point()  # first, what one process does once (imports, compiled kernels), not counted for every point
    started = not tracemalloc.is_tracing()
    if started:
        tracemalloc.start()
    try:
        gc.collect()
        before = tracemalloc.get_traced_memory()[0]
        held = one_point()
        gc.collect()
        size = tracemalloc.get_traced_memory()[0] - before
    finally:
        if started:
            tracemalloc.stop()
    del held
    return max(size, 1)


def check_point_list(axes: list[Axis], total: int, per_point: int, limit: int) -> None:
    """Refuse a grid whose points would not fit in ``limit`` bytes (``--max-memory``), before one is built."""
    from uavsim.scenario.budget import human

    need = total * per_point
    if need > limit:
        sizes = " x ".join(str(len(a.values)) for a in axes)
        raise ScenarioError(next((a.source for a in axes if a.source != CMDLINE), CMDLINE), "points",
                            f"{sizes} = {total} points need about {human(need)} of memory in this process "
                            f"({human(per_point)} each, held while the sweep runs), more than --max-memory "
                            f"{human(limit)}; give fewer values")


#: The source a strategy's factory names in its refusals: it does not know which file the scenario came from.
UNNAMED = "<scenario>"


def build_agents(sess: Session, modes) -> None:
    """Each mode's batch built for one run, as a unit of the sweep builds it, with no slot simulated
    (:func:`uavsim.api.build_check`): what a strategy refuses only once it sees the batch (mode 6 with no
    registered policy, or a policy name that is not registered) is refused here, before a cluster or an
    output folder exists."""
    pairs = mode_scenarios(sess, modes)
    try:
        build_check(sess, pairs)
    except ScenarioError:
        for mode, pair in zip(modes, pairs):  # which mode: each again alone
            try:
                build_check(sess, [pair])
            except ScenarioError as exc:
                raise ModeRefused(mode, exc) from None
        raise


class ModeRefused(ScenarioError):
    """A mode's strategy refused the scenario as its batch was built (``mode``: which mode)."""

    def __init__(self, mode: int, exc: ScenarioError) -> None:
        super().__init__(exc.source, exc.key, f"mode {mode}: {exc.reason}")
        self.mode, self.refused = mode, exc

    def __reduce__(self):
        return type(self), (self.mode, self.refused)


def _copy(d: dict) -> dict:
    import copy

    return copy.deepcopy(d)
