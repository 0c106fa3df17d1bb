"""Region choice: where the relay serves, and which regions the sensing UAVs serve."""

from __future__ import annotations

import numpy as np

from uavsim import Strategy, hookimpl
from uavsim.physics.channel import distance
from uavsim.physics.topology import cell_points


def nearest_receiver(sit) -> int:
    """The region whose centre (at UAV altitude) is nearest in 3-D to PR; ties to the lower index.

    The primary region of the authors' code (docs/model.md#primary-region).
    """
    return int(np.argmin(distance(cell_points(sit.region_centres, sit.h_uav), sit.pr)))


def best_throughput(sit) -> int:
    """The region whose centre gives the highest unfaded relay rate R_PU (eq:searchprimary).

    The paper's "search algorithm which picks the best region for the primary
    network based on the throughput metric" (docs/model.md#primary-region):
    one rate per region, O(M).
    ``np.argmax`` takes the first maximum, so ties go to the lower index.
    """
    return int(np.argmax(sit.rates.relay_rate(sit.region_centres)))


def random_primary(sit) -> int:
    """A uniformly random region, from the run's allocation stream."""
    return int(sit.rng.integers(len(sit.region_centres)))


def by_priority(sit, primary: int, count: int) -> list[int]:
    """The ``count`` regions of highest priority other than ``primary``; ties to the lower index.

    The sensing regions of docs/model.md#sensing-regions.
    """
    order = np.argsort(-np.asarray(sit.priority, dtype=float), kind="stable")
    return [int(r) for r in order if r != primary][:count]


def random_sensing(sit, primary: int, count: int) -> list[int]:
    """``count`` distinct regions other than ``primary``, uniformly without replacement."""
    others = np.array([r for r in range(len(sit.region_centres)) if r != primary])
    return [int(r) for r in sit.rng.choice(others, size=count, replace=False)]


@hookimpl
def uavsim_strategies():
    return [
        Strategy("primary_region", "best-throughput", lambda p: best_throughput,
                 "region whose centre gives the highest unfaded relay rate R_PU (docs/model.md#primary-region)"),
        Strategy("primary_region", "nearest-receiver", lambda p: nearest_receiver,
                 "region whose centre is nearest to the primary receiver"),
        Strategy("primary_region", "random", lambda p: random_primary, "uniformly random region"),
        Strategy("sensing_regions", "priority", lambda p: by_priority,
                 "the N-1 regions of highest priority other than the primary"),
        Strategy("sensing_regions", "random", lambda p: random_sensing,
                 "N-1 random regions other than the primary"),
    ]
