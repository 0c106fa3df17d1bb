"""A mode's name in legends and tables, derived from the strategies it declares.

The name says how the mode differs from the proposed one (mode 0, docs/model.md#modes): the
strategies that differ, grouped by strategy name, in the order of the extension
points, the groups joined by "; " (no comma: the name is a cell of the figures'
CSVs). Modes 0-4 of ``uavsim_plugins.modes`` come out as "proposed", "random
relay + allocation", "random regions + relay + allocation", "random regions" and
"random-walk mobility"; a plugin's mode gets its name the same way (mode 5:
"policy mobility"). Nothing here is a hand-kept list of modes.
"""

from __future__ import annotations

from uavsim.plugin.protocol import EXTENSION_POINTS

#: How a legend names an extension point (a point not listed here: its name with spaces).
POINT_WORDS = {"primary_region": "primary region", "sensing_regions": "sensing regions", "relay": "relay",
               "sensing_allocation": "allocation", "mobility": "mobility", "reward": "reward"}
PROPOSED = "proposed"


def _words(points: list[str]) -> list[str]:
    words = [POINT_WORDS.get(p, p.replace("_", " ")) for p in points]
    if "primary region" in words and "sensing regions" in words:  # both regions: one word, where the first was
        words[words.index("primary region")] = "regions"
        words.remove("sensing regions")
    return words


def mode_name(strategies: dict[str, str], reference: dict[str, str] | None) -> str:
    """The name of a mode whose points take ``strategies`` (point -> strategy name), against ``reference``
    (the proposed mode's); ``""`` when there is no reference to compare with."""
    if not reference:
        return ""
    # The extension points, and any other point the reference names (what a run's scenario adds, such as its
    # disaster model, is not the mode's).
    order = [p for p in EXTENSION_POINTS if p in strategies] + sorted(
        p for p in set(strategies) & set(reference) if p not in EXTENSION_POINTS)
    differing: dict[str, list[str]] = {}
    for point in order:
        if strategies[point] != reference.get(point):
            differing.setdefault(strategies[point], []).append(point)
    if not differing:
        return PROPOSED
    return "; ".join(f"{name} {' + '.join(_words(points))}" for name, points in differing.items())


def legend(label: str, name: str | None) -> str:
    """A series' label: ``"0 proposed"``, ``"1 random relay + allocation"``; ``"mode 7"`` when nameless."""
    return f"{label} {name}" if name else f"mode {label}"


def names_of(modes: list[dict], reference: dict[str, str] | None) -> dict[str, str]:
    """``{label: name}`` of a manifest's ``modes`` entries: the recorded name, else derived from their strategies."""
    return {str(m["mode"]): m["name"] if "name" in m else
            mode_name({p: strategy["name"] for p, strategy in m.get("strategies", {}).items()}, reference) for m in modes}
