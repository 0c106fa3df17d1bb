"""A third-party allocation plugin that asks the emergency centre's rate model for rates.

``sit.rates`` (a :class:`uavsim.physics.ratemap.RateModel`) evaluates R_PU
(eq:R_PU) and R_SE (eq:R_SE) at any cells, vectorised, with the scenario's
radio parameters and the nodes where they are now. Nothing here re-derives
a path loss or imports the engine.

* ``primary_region = "best-relay-cell"``: the region holding the grid cell of
  highest unfaded R_PU (every cell of every region evaluated in one call),
  ties to the lower region;
* ``sensing_regions = "priority-rate"``: the regions of highest expected
  priority-weighted sensing rate ``p(r) * R_SE(centre of r)`` other than the
  primary, ties to the lower index.

Use it with ``uavsim run -p rate_aware_regions --set strategies.sensing_regions=priority-rate``.
"""

import numpy as np

import uavsim


def best_relay_cell(sit) -> int:
    cells = np.stack([sit.region_cells(r) for r in range(len(sit.region_centres))])  # (M, R1*R2, 2)
    best = sit.rates.relay_rate(cells).max(axis=1)  # (M,): one vectorised call for the whole grid
    return int(np.argmax(best))


def priority_rate(sit, primary, count):
    score = np.asarray(sit.priority) * sit.rates.sensing_rate(sit.region_centres)  # share 1: whole second half
    order = np.argsort(-score, kind="stable")
    return [int(r) for r in order if r != primary][:count]


@uavsim.hookimpl
def uavsim_strategies():
    return [
        uavsim.Strategy("primary_region", "best-relay-cell", lambda params: best_relay_cell,
                        "region holding the cell of highest R_PU"),
        uavsim.Strategy("sensing_regions", "priority-rate", lambda params: priority_rate,
                        "regions of highest priority x R_SE at the centre"),
    ]
