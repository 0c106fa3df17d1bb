"""Rate maps: a UAV's rate at every cell of its region.

Nodes are fixed and UAVs live on grid cells, so the rate a UAV would get at
each cell of its region is computed once per allocation (and per fading draw
for the relay) with the pure functions of :mod:`uavsim.physics.channel`; a slot then
only looks its cell up.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavsim.physics.channel import (distance, path_gain, relay_rate, sensing_rate, snr, time_shares,
                                    two_hop_sensing_rate)
from uavsim.physics.shadowing import shadowing_gain
from uavsim.physics.topology import Regions, cell_points, local_cells

MW, NW = 1e-3, 1e-9


@dataclass(frozen=True)
class Radio:
    """Radio parameters in SI units."""

    p_pt: float  # W
    p_uav: float  # W
    noise: float  # W
    exponent: float
    cell_m: float
    h_uav: float
    # The sensing link (docs/model.md#channel): "direct" (eq:R_SE) or "two-hop" (the authors' code).
    sensing_link: str = "direct"
    p_uav_ec: float | None = None  # W, a sensing UAV's power towards the EC; None: p_uav
    p_source: float = 20.0 * MW  # W, the source node's ("two-hop")
    source: tuple[float, float, float] | None = None  # cell units, the source node ("two-hop")
    # The terrain's shadowing gain on |h|^2 at every cell (L1, L2), or None: free space (docs/model.md#shadowing).
    shadow: np.ndarray | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_scenario(cls, s) -> "Radio":  # s: a resolved scenario (uavsim.scenario.schema.Scenario)
        r, w = s.radio, s.world
        l2 = w.grid[1]
        # The authors' location_gen.py: X_S = -5, Y_S = L/2, Z_S = 10 (their UAVs' height).
        source = r.source if r.source is not None else (-5.0, l2 / 2, w.h_uav)
        p_ec = r.p_uav_ec_mw if r.p_uav_ec_mw is not None else r.p_uav_mw
        shadow = shadowing_gain(tuple(w.grid), r.shadowing_db, r.shadowing_cells, r.shadowing_seed)
        return cls(r.p_pt_mw * MW, r.p_uav_mw * MW, r.noise_nw * NW,
                   r.path_loss_exponent, w.cell_m, w.h_uav, r.sensing_link, p_ec * MW,
                   r.p_source_mw * MW, tuple(float(x) for x in source), shadow)

    @property
    def ec_power(self) -> float:
        """A sensing UAV's transmit power towards the EC, W."""
        return self.p_uav if self.p_uav_ec is None else self.p_uav_ec

    def cell_gain(self, cells) -> np.ndarray | None:
        """The shadowing gain of a UAV over grid ``cells`` ``(..., 2)``, shape ``(...)``; None without shadowing."""
        if self.shadow is None:
            return None
        cells = np.asarray(cells)
        return self.shadow[cells[..., 0], cells[..., 1]]


def _snr_at(radio: Radio, power: float, points, node, gain=None) -> np.ndarray:
    """SNR ``P |h|^2 / sigma^2`` of the link between 3-D ``points`` and ``node`` (docs/model.md#channel).

    ``gain`` (None: 1) multiplies ``|h|^2``: the shadowing of the UAV's cell (docs/model.md#shadowing)."""
    h2 = path_gain(distance(points, node), radio.cell_m, radio.exponent)
    return snr(power, h2 if gain is None else h2 * gain, radio.noise)


def relay_snrs_at(radio: Radio, cells, pt, pr) -> tuple[np.ndarray, np.ndarray]:
    """Unfaded SNRs ``(g1, g2)`` of PT -> relay and relay -> PR for a relay over ``cells`` ``(..., 2)``."""
    pts, gain = cell_points(cells, radio.h_uav), radio.cell_gain(cells)
    return _snr_at(radio, radio.p_pt, pts, pt, gain), _snr_at(radio, radio.p_uav, pts, pr, gain)


def sensing_rate_points(radio: Radio, points, ec, share=1.0, gain=None) -> np.ndarray:
    """A sensing UAV's rate at 3-D ``points`` ``(..., 3)`` under ``radio.sensing_link`` (docs/model.md#channel).

    ``"direct"``: R_SE (eq:R_SE), one hop to the EC with time share ``share``. ``"two-hop"``: the
    authors' amplify-and-forward link from the source node through the UAV to the EC, which has no
    time share, so ``share`` is not applied. ``gain`` (``(...)``, None: 1) multiplies ``|h|^2`` of every
    link: the shadowing of the cells under ``points``.
    """
    g_ec = _snr_at(radio, radio.ec_power, points, ec, gain)
    if radio.sensing_link == "two-hop":
        return two_hop_sensing_rate(_snr_at(radio, radio.p_source, points, np.asarray(radio.source), gain), g_ec)
    return sensing_rate(share, g_ec)


def sensing_rate_at(radio: Radio, cells, ec, share=1.0) -> np.ndarray:
    """A sensing UAV's rate (eq:R_SE, or the two-hop link) over ``cells`` ``(..., 2)`` with time share ``share``."""
    return sensing_rate_points(radio, cell_points(cells, radio.h_uav), ec, share, radio.cell_gain(cells))


@dataclass(frozen=True)
class RateModel:
    """The scenario's rates at any cells, for the emergency centre (eq:R_PU, eq:R_SE).

    ``cells`` is any integer array ``(..., 2)`` of grid cells; the UAV hovers
    over them at ``radio.h_uav``, and every method returns one value per cell,
    shape ``(...)``. The channel is the unfaded one: the centre plans without
    knowing the fading draws (docs/model.md#primary-region). The nodes are those at the moment of
    the allocation, so a re-allocation after PT or PR moved sees them moved.
    """

    radio: Radio
    pt: np.ndarray  # (3,) primary transmitter, cell units
    pr: np.ndarray  # (3,) primary receiver
    ec: np.ndarray  # (3,) emergency centre

    def relay_snrs(self, cells) -> tuple[np.ndarray, np.ndarray]:
        """Unfaded SNRs ``(g1, g2)`` of PT -> relay and relay -> PR for a relay over ``cells``."""
        return relay_snrs_at(self.radio, cells, self.pt, self.pr)

    def relay_rate(self, cells, fade=(1.0, 1.0)) -> np.ndarray:
        """R_PU (eq:R_PU) of a relay over ``cells``; ``fade`` multiplies ``|h|^2`` of the two links."""
        g1, g2 = self.relay_snrs(cells)
        return relay_rate(fade[0] * g1, fade[1] * g2)

    def sensing_rate(self, cells, share=1.0) -> np.ndarray:
        """R_SE (eq:R_SE) of a sensing UAV over ``cells`` with time share ``share`` (1: the whole second half).

        Under ``radio.sensing_link = "two-hop"`` the authors' two-hop rate, which takes no share."""
        return sensing_rate_at(self.radio, cells, self.ec, share)


def relay_snrs(regions: Regions, region: int, radio: Radio, pt, pr) -> tuple[np.ndarray, np.ndarray]:
    """Unfaded SNRs ``(g1, g2)`` of PT -> relay and relay -> PR at every cell of ``region``."""
    return relay_snrs_at(radio, regions.cells(region), pt, pr)


def relay_map(regions: Regions, region: int, radio: Radio, pt, pr, fade=(1.0, 1.0)) -> np.ndarray:
    """R_PU (eq:R_PU) at every cell of ``region``, ``(R1*R2,)``.

    ``fade`` multiplies ``|h|^2`` of PT -> relay and relay -> PR (slow Rayleigh fading, docs/model.md#channel).
    """
    g1, g2 = relay_snrs(regions, region, radio, pt, pr)
    return relay_rate(fade[0] * g1, fade[1] * g2)


def sensing_map(regions: Regions, region: int, radio: Radio, ec, share: float) -> np.ndarray:
    """R_SE_i (eq:R_SE) at every cell of ``region`` for a UAV with time share ``share``."""
    return sensing_rate_at(radio, regions.cells(region), ec, share)


def sensing_maps(regions: Regions, region, radio: Radio, ec, shares) -> np.ndarray:
    """:func:`sensing_map` for many UAVs at once: ``(n, R1*R2)`` for regions ``region[k]`` and shares ``shares[k]``.

    The same elementwise operations on stacked cells, so the values are those of
    :func:`sensing_map` bit for bit, without a Python call per UAV (1,000 UAVs).
    """
    cells = regions.origins()[np.asarray(region)][:, None, :] + local_cells(regions.shape)[None, :, :]
    return sensing_rate_points(radio, cell_points(cells, radio.h_uav), ec, np.asarray(shares, dtype=float)[:, None],
                               radio.cell_gain(cells))


#: Cells of the rate maps computed in one numpy pass: it bounds the pass's temporaries (a few dozen arrays of
#: this many floats). 2^16 rather than 2^20: the 10,000-UAV command (1M cells) peaked 30 MB lower, same time.
CHUNK_CELLS = 1 << 16


def lane_maps(regions: Regions, radio: Radio, nodes: dict, priority, region, relay: int, fade) -> np.ndarray:
    """Rate maps ``(N, R1*R2)`` of one lane's UAVs: R_PU for the relay, R_SE_i for the others.

    UAVs without a task (region ``-1``) get a map of zeros.
    """
    region = np.asarray(region)
    n = len(region)
    maps = np.zeros((n, regions.states))
    sensing = np.flatnonzero((np.arange(n) != relay) & (region >= 0))
    if relay >= 0:
        maps[relay] = relay_map(regions, int(region[relay]), radio, nodes["pt"], nodes["pr"], fade)
    if len(sensing):
        shares = time_shares(np.asarray(priority, dtype=float)[region[sensing]])
        step = max(1, CHUNK_CELLS // regions.states)
        for k in range(0, len(sensing), step):
            part = sensing[k:k + step]
            maps[part] = sensing_maps(regions, region[part], radio, nodes["ec"], shares[k:k + step])
    return maps
