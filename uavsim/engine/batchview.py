"""What the observer hooks see of a batch: the engine's implementation of :class:`uavsim.plugin.protocol.BatchView`.

The protocol lives in the plugin layer, which never imports the engine; this class reads the batch's
parts (:mod:`uavsim.engine.lanestate`, :mod:`uavsim.engine.channelmaps`) where their types are known,
and hands every array out read-only.
"""

from __future__ import annotations


import numpy as np

from uavsim.plugin.protocol import read_only


class LiveBatchView:
    """A read-only look at a live :class:`uavsim.engine.batch.Batch` (one object for the batch's whole life)."""

    def __init__(self, b) -> None:  # b: the uavsim.engine.batch.Batch, which builds its view
        self._b = b

    # -- fixed for the batch --
    @property
    def label(self) -> str:
        return self._b.label

    @property
    def runs(self) -> tuple[int, ...]:
        return tuple(self._b.runs)

    @property
    def lanes(self) -> int:
        return self._b.lanes

    @property
    def uavs(self) -> int:
        return self._b.uavs

    @property
    def steps(self) -> int:
        return self._b.steps

    @property
    def scenario(self):
        return self._b.scenario  # frozen: a plugin reads it (``view.scenario.world.grid``), never changes it

    @property
    def regions(self):
        return self._b.world.regions

    @property
    def start_cells(self) -> np.ndarray:
        return read_only(self._b.world.cells)

    @property
    def available(self) -> np.ndarray:
        return read_only(self._b.available)

    @property
    def next_state(self) -> np.ndarray:
        return read_only(self._b.next_state)

    @property
    def greedy(self):
        return getattr(self._b.agent, "greedy", None)

    @property
    def hazards(self) -> list:
        return [m.hazard for m in self._b.disasters if hasattr(m, "hazard")]

    # -- the emergency centre's state --
    @property
    def allocations(self) -> tuple:
        return tuple(self._b.centre.allocations)

    @property
    def region(self) -> np.ndarray:
        return read_only(self._b.centre.region)

    @property
    def relay(self) -> np.ndarray:
        return read_only(self._b.centre.relay)

    @property
    def is_relay(self) -> np.ndarray:
        return read_only(self._b.slots.is_relay)

    @property
    def home(self) -> np.ndarray:
        return read_only(self._b.fleet.home)

    @property
    def joined(self) -> np.ndarray:
        return read_only(self._b.fleet.joined)

    @property
    def failed(self) -> np.ndarray:
        return read_only(self._b.fleet.failed)

    @property
    def priority(self) -> np.ndarray:
        return read_only(self._b.centre.priority)

    @property
    def nodes(self) -> list:
        return [{k: v.copy() for k, v in n.items()} for n in self._b.centre.nodes]

    @property
    def maps(self) -> np.ndarray:
        return read_only(self._b.channel.maps)

    @property
    def start_state(self) -> np.ndarray:
        return read_only(self._b.fleet.start_state)

    # -- live, slot by slot --
    @property
    def state(self) -> np.ndarray:
        return read_only(self._b.slots.state)

    @property
    def energy(self) -> np.ndarray:
        return read_only(self._b.slots.energy)

    @property
    def alive(self) -> np.ndarray:
        return read_only(self._b.slots.alive)

    @property
    def flight(self) -> np.ndarray:
        return read_only(self._b.slots.flight)
