"""The wildfire disaster model: a stochastic cellular automaton on the grid.

Every step (``disaster.every`` slots) each burning cell sets fire to each of
its four neighbours with probability ``spread``, raised towards the wind and
lowered against it: ``spread * (1 + wind_bias * cos(angle to the wind))``,
clipped to [0, 1]. A cell burns for ``burn_steps`` steps, then is burnt out
(``burn_steps = 0``: it burns for ever). A region's priority is
``base + the share of its cells on fire``.

Parameters, in the scenario's ``[plugin.wildfire]`` table:

=============  ===============  =========================================================
key            default          meaning
=============  ===============  =========================================================
ignitions      one random cell  cells ``[[x, y], ...]`` on fire at the start
spread         0.15             probability per step that fire crosses to a neighbour
wind           [0, 0]           wind direction ``[wx, wy]`` (any length; [0, 0]: none)
wind_bias      0.0              in [0, 1]: how much the wind favours spreading downwind
burn_steps     20               steps a cell burns before it is burnt out (0: never)
base           0.01             priority of a region with no fire (>= 0)
=============  ===============  =========================================================
"""

from __future__ import annotations

import numpy as np

from uavsim import DisasterModel, ScenarioError, hookimpl, show

#: The ``[plugin.wildfire]`` keys: name -> (kind, default, doc, bounds), declared in :func:`uavsim_addparameters`.
PARAMETERS = {
    "ignitions": ("cells", None, "cells [[x, y], ...] on fire at the start (default: one random cell)", {}),
    "spread": ("float", 0.15, "probability per step that fire crosses to a neighbour",
               {"low": 0, "high": 1, "interval": True}),
    "wind": ("vector", [0.0, 0.0], "wind direction [wx, wy] (any length; [0, 0]: none)",
             {"low": -1e6, "high": 1e6, "interval": True}),
    "wind_bias": ("float", 0.0, "how much the wind favours spreading downwind", {"low": 0, "high": 1, "interval": True}),
    "burn_steps": ("int", 20, "steps a cell burns before it is burnt out (0: never)", {"low": 0, "high": 2**31}),
    "base": ("float", 0.01, "priority of a region with no fire", {"low": 0, "high": 1e6}),
}
DEFAULTS = {k: v[1] for k, v in PARAMETERS.items()}
# Neighbour offsets in the order Up, Down, Left, Right (as the actions).
_DIRS = np.array([[0, 1], [0, -1], [-1, 0], [1, 0]])


class Wildfire:
    """The fire of one run."""

    def __init__(self, params: dict, regions, rng: np.random.Generator) -> None:
        p = {**DEFAULTS, **params}
        self.regions, self.rng = regions, rng
        self.l1, self.l2 = regions.grid
        self.burn_steps = int(p["burn_steps"])
        self.base = float(p["base"])
        wind = np.asarray(p["wind"], dtype=float)
        norm = np.hypot(*wind)
        cos = (_DIRS @ wind) / norm if norm > 0 else np.zeros(4)
        self.p_dir = np.clip(float(p["spread"]) * (1.0 + float(p["wind_bias"]) * cos), 0.0, 1.0)
        self.age = np.zeros((self.l1, self.l2), dtype=np.int64)  # 0 unburnt, k > 0 burning for k steps, -1 burnt out
        ign = p["ignitions"]
        if ign is None:
            ign = [[int(rng.integers(self.l1)), int(rng.integers(self.l2))]]
        for x, y in ign:
            self.age[x, y] = 1

    def burning(self) -> np.ndarray:
        return self.age > 0

    def hazard(self) -> np.ndarray:
        """The fire on the grid ``(L1, L2)``: 1 burning, -1 burnt out, 0 untouched (for ``uavsim animate``)."""
        return np.sign(self.age)

    def priority(self) -> np.ndarray:
        r1, r2 = self.regions.shape
        mx, my = self.regions.split
        share = self.burning().reshape(mx, r1, my, r2).mean(axis=(1, 3)).reshape(-1)
        return self.base + share

    def step(self) -> np.ndarray:
        fire = self.burning()
        catch = np.zeros_like(fire)
        for (dx, dy), p in zip(_DIRS, self.p_dir):
            # Cells whose neighbour at -(dx, dy) burns catch fire with probability p.
            src = np.zeros_like(fire)
            xs = slice(max(dx, 0), self.l1 + min(dx, 0))
            ys = slice(max(dy, 0), self.l2 + min(dy, 0))
            xt = slice(max(-dx, 0), self.l1 + min(-dx, 0))
            yt = slice(max(-dy, 0), self.l2 + min(-dy, 0))
            src[xs, ys] = fire[xt, yt]
            catch |= src & (self.rng.random(fire.shape) < p)
        self.age[fire] += 1
        if self.burn_steps:
            self.age[self.age > self.burn_steps] = -1
        self.age[catch & (self.age == 0)] = 1
        return self.priority()


def check(params, grid, source: str) -> None:
    """Ignitions must lie on the grid (types and ranges are checked from the declarations)."""
    ign = params.ignitions
    if ign is not None:
        ok = ign and all(0 <= c[0] < grid[0] and 0 <= c[1] < grid[1] for c in ign)
        if not ok:
            raise ScenarioError(source, "plugin.wildfire.ignitions",
                                f"must be a non-empty list of grid cells [[x, y], ...], got {show([list(c) for c in ign])}")


@hookimpl
def uavsim_addparameters(parameters):
    for name, (kind, default, doc, bounds) in PARAMETERS.items():
        parameters.add("wildfire", name, kind, default, doc, **bounds)


@hookimpl
def uavsim_disaster_models():
    return [DisasterModel("wildfire", Wildfire, "stochastic cellular-automaton fire; priority = share of cells burning")]


@hookimpl
def uavsim_configure(scenario, source):
    if scenario.disaster.model == "wildfire" or "wildfire" in scenario.plugin:
        check(scenario.plugin.wildfire, scenario.world.grid, source)
