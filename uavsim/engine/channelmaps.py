"""The channel part of a batch: every lane's rate maps, its relay's SNRs and the fading draws.

One concern of the engine's batch (:mod:`uavsim.engine.batch`): the slot kernels read
``maps`` (each UAV's rate at every cell of its region, eq:R_PU / eq:R_SE), the
emergency centre sets them at every allocation, fading redraws the relay's,
and a moved PT or PR refreshes them (:mod:`uavsim.engine.events`). The physics is in
:mod:`uavsim.physics.ratemap` and :mod:`uavsim.physics.channel`.
"""

from __future__ import annotations

import numpy as np

from uavsim.physics import rng as streams
from uavsim.physics.channel import relay_rate
from uavsim.physics.ratemap import lane_maps, relay_snrs
from uavsim.scenario.schema import Scenario


class ChannelMaps:
    """Rate maps ``(lanes, uavs, S)``, relay SNRs ``(2, lanes, S)`` and fading gains ``(lanes, 2)`` of a batch."""

    def __init__(self, world, scenario: Scenario, runs, uavs: int) -> None:
        lanes, states = len(runs), world.regions.states
        self.world = world
        self.faded = scenario.radio.fading != "none"
        self.fading = streams.LaneStreams(scenario.seed, runs, streams.FADING)
        self.maps = np.zeros((lanes, uavs, states))
        self.relay_snr = np.zeros((2, lanes, states))  # unfaded SNRs PT -> relay, relay -> PR
        self.fade = np.ones((lanes, 2))
        self.lane_index = np.arange(lanes)
        self.memo: dict = {}

    def allocate(self, lane: int, a, nodes: dict, priority: np.ndarray) -> None:
        """The lane's maps and relay SNRs under allocation ``a`` (unfaded until the next draw is applied).

        Lanes share the world, so lanes with the same allocation, nodes and
        priorities (every run of a deterministic mode) share one computation.
        """
        w = self.world
        key = (a.region.tobytes(), int(a.relay), priority.tobytes(), *(nodes[k].tobytes() for k in sorted(nodes)))
        if key not in self.memo:
            if len(self.memo) >= 64:  # dynamic scenarios: nodes and priorities keep changing
                self.memo.clear()
            maps = lane_maps(w.regions, w.radio, nodes, priority, region=a.region, relay=a.relay, fade=(1.0, 1.0))
            snrs = relay_snrs(w.regions, int(a.region[a.relay]), w.radio, nodes["pt"], nodes["pr"]) \
                if a.relay >= 0 else 0.0
            self.memo[key] = (maps, snrs)
        self.maps[lane], self.relay_snr[:, lane] = self.memo[key]

    def redraw_fading(self, relay: np.ndarray) -> None:
        """Slow Rayleigh fading: new ``Exp(1)`` gains on PT -> relay and relay -> PR for every lane."""
        if not self.faded:
            return
        self.fade[:] = self.fading.exponential(2)
        self.apply_fading(relay)

    def apply_fading(self, relay: np.ndarray, lanes=None) -> None:
        """The relays' rate maps under the current fading draw (all lanes, or ``lanes``)."""
        if not self.faded:
            return
        lanes = self.lane_index if lanes is None else np.asarray(lanes, dtype=np.int64)
        lanes = lanes[relay[lanes] >= 0]
        self.maps[lanes, relay[lanes]] = relay_rate(self.fade[lanes, :1] * self.relay_snr[0, lanes],
                                                    self.fade[lanes, 1:] * self.relay_snr[1, lanes])

    def refresh_relay(self, lane: int, relay: np.ndarray, region: int, nodes: dict) -> None:
        """PT or PR moved: the lane's relay map follows (the primary region changes only with an allocation)."""
        r = relay[lane]
        if r < 0:
            return
        w = self.world
        self.relay_snr[:, lane] = relay_snrs(w.regions, int(region), w.radio, nodes["pt"], nodes["pr"])
        if self.faded:
            self.apply_fading(relay, [lane])
        else:
            self.maps[lane, r] = relay_rate(self.relay_snr[0, lane], self.relay_snr[1, lane])
