"""The run options every front door shares (``runs`` ... ``sets``), as one value passed by name.

``uavsim run``/``compare``/``validate``/``sweep``, :func:`uavsim.simulate`, :func:`uavsim.compare`,
:func:`uavsim.parallel_env` and :func:`uavsim.run_sweep` take the same options; each builds one
:class:`RunOptions` and turns it into the scenario overrides it stands for.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from uavsim.plugin.errors import UsageError, show
from uavsim.scenario.schema import deep_update, nest

#: The scenario key each option sets (``sets`` holds any dotted keys besides).
KEYS = {"runs": "runs", "episodes": "episodes", "steps": "steps", "grid": "world.grid", "regions": "world.regions",
        "uavs": "uav.count", "seed": "seed", "mode": "mode"}


@dataclass(frozen=True)
class RunOptions:
    """The common options; ``None`` leaves a scenario key alone. ``sets``: ``{dotted key: value}`` (``--set``)."""

    runs: int | None = None
    episodes: int | None = None
    steps: int | None = None
    grid: int | None = None
    regions: int | None = None
    uavs: int | None = None
    seed: int | None = None
    mode: int | None = None
    sets: dict | None = None

    @classmethod
    def of(cls, given: Mapping) -> "RunOptions":
        """The options among ``given`` (a function's ``locals()`` or keyword arguments): every entry named like a
        field and not None, so that a function offering the options as keywords spells them once, here."""
        return cls(**{f.name: given[f.name] for f in dataclasses.fields(cls) if given.get(f.name) is not None})

    @classmethod
    def from_args(cls, args, **given) -> "RunOptions":
        """The options of a parsed command line (argparse's namespace); ``given`` replaces or adds fields
        (``sets`` from ``--set``, ``mode=None`` for a comparison)."""
        names = [f.name for f in dataclasses.fields(cls)]
        return cls(**{name: getattr(args, name, None) for name in names if name not in given}, **given)

    def overrides(self) -> dict:
        """The nested override dict these options stand for; :class:`UsageError` for ``sets`` that is no dict."""
        sets = self.sets
        if sets is not None and (not isinstance(sets, Mapping) or not all(isinstance(k, str) for k in sets)):
            raise UsageError(f"sets must be a dict of dotted keys to values, like {{'learning.alpha': 0.2}}, got "
                             f"{type(sets).__name__} {show(sets)}")
        out: dict = {}
        for name, key in KEYS.items():
            value = getattr(self, name)
            if value is not None:
                deep_update(out, nest(key, value))
        for key, value in (self.sets or {}).items():
            deep_update(out, nest(key, value))
        return out
