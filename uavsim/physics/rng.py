"""Random streams: one seed per scenario, one independent stream per run and purpose.

A run's streams derive from ``SeedSequence(seed, spawn_key=(RUN, run, purpose))``
alone, so a run's results never depend on which other runs were computed with
it, in what order, or where. Purposes are separate streams so that, e.g., a
different allocation strategy does not shift the mobility draws.
"""

from __future__ import annotations

import numpy as np

SCENARIO, RUN = 0, 1
#: Purposes of a run's streams. Never renumber: it would change every result.
ALLOCATION, FADING, MOBILITY, EVENTS, EVENT_TIMES, DISASTER = 0, 1, 2, 3, 4, 5
#: Purposes of the scenario-level stream. TERRAIN is keyed by the terrain's own seed, not the scenario's.
TOPOLOGY, TERRAIN = 0, 1


def generator(seed: int, *key: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=tuple(key))))


def topology_stream(seed: int) -> np.random.Generator:
    """The stream the topology (nodes, UAV cells and energies) is drawn from."""
    return generator(seed, SCENARIO, TOPOLOGY)


def terrain_stream(seed: int) -> np.random.Generator:
    """The stream a terrain's shadowing field is drawn from (:mod:`uavsim.physics.shadowing`)."""
    return generator(seed, SCENARIO, TERRAIN)


def run_stream(seed: int, run: int, purpose: int) -> np.random.Generator:
    return generator(seed, RUN, run, purpose)


class LaneStreams:
    """One generator per lane (run) for one purpose.

    Strategies that need randomness every slot should draw a whole episode's
    worth at once with :meth:`uniform` rather than per slot.
    """

    def __init__(self, seed: int, runs, purpose: int) -> None:
        self.runs = list(runs)
        self.generators = [run_stream(seed, r, purpose) for r in self.runs]

    def __len__(self) -> int:
        return len(self.generators)

    def __getitem__(self, lane: int) -> np.random.Generator:
        return self.generators[lane]

    def uniform(self, *shape: int, out: np.ndarray | None = None) -> np.ndarray:
        """Uniform draws on [0, 1): ``(lanes, *shape)``, each lane from its own stream.

        Pass the previous episode's array as ``out`` to refill it instead of
        allocating a new one.
        """
        full = (len(self.generators),) + shape
        if out is None or out.shape != full or out.dtype != np.float64:
            out = np.empty(full)
        for lane, g in enumerate(self.generators):
            g.random(out=out[lane])
        return out

    def exponential(self, *shape: int) -> np.ndarray:
        """``Exp(1)`` draws ``(lanes, *shape)``, each lane from its own stream."""
        out = np.empty((len(self.generators),) + shape)
        for lane, g in enumerate(self.generators):
            out[lane] = g.standard_exponential(shape)
        return out
