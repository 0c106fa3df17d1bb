"""Rate maps: a UAV's rate at every cell of its region.

Nodes are fixed and UAVs live on grid cells, so the rate a UAV would get at
each cell of its region is computed once per allocation (and per fading draw
for the relay) with the pure functions of :mod:`uavsim.physics.channel`; a slot then
only looks its cell up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.physics.channel import distance, path_gain, relay_rate, sensing_rate, snr, time_shares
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

    @classmethod
    def from_scenario(cls, s: dict) -> "Radio":
        r, w = s["radio"], s["world"]
        return cls(r["p_pt_mw"] * MW, r["p_uav_mw"] * MW, r["noise_nw"] * NW,
                   r["path_loss_exponent"], w["cell_m"], w["h_uav"])


def _snr_at(radio: Radio, power: float, points, node) -> np.ndarray:
    """SNR ``P |h|^2 / sigma^2`` of the link between 3-D ``points`` and ``node`` (docs/model.md#channel)."""
    return snr(power, path_gain(distance(points, node), radio.cell_m, radio.exponent), radio.noise)


def relay_snrs_at(radio: Radio, cells, pt, pr) -> tuple[np.ndarray, np.ndarray]:
    """Unfaded SNRs ``(g1, g2)`` of PT -> relay and relay -> PR for a relay over ``cells`` ``(..., 2)``."""
    pts = cell_points(cells, radio.h_uav)
    return _snr_at(radio, radio.p_pt, pts, pt), _snr_at(radio, radio.p_uav, pts, pr)


def sensing_rate_at(radio: Radio, cells, ec, share=1.0) -> np.ndarray:
    """R_SE (eq:R_SE) of a sensing UAV over ``cells`` ``(..., 2)`` with time share ``share``."""
    return sensing_rate(share, _snr_at(radio, radio.p_uav, cell_points(cells, radio.h_uav), ec))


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
        """R_SE (eq:R_SE) of a sensing UAV over ``cells`` with time share ``share`` (1: the whole second half)."""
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
    pts = cell_points(cells, radio.h_uav)
    gain = snr(radio.p_uav, path_gain(distance(pts, ec), radio.cell_m, radio.exponent), radio.noise)
    return sensing_rate(np.asarray(shares, dtype=float)[:, None], gain)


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
