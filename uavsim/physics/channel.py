"""Channel and rates: pure functions on numpy arrays (docs/model.md#channel).

Distances are in cell units and scaled by ``cell_m`` to metres; powers in
watts; rates in bit/s/Hz. Every function broadcasts over leading axes, so the
same code serves one UAV, all UAVs of a lane, or a whole batch of lanes.
"""

from __future__ import annotations

import numpy as np

# log2 and power from here, not numpy's: numpy's are CPU-dispatched (AVX-512 or not) and differ in
# the last bit between machines; these give the same bits everywhere.
from uavsim.physics.transcendental import log2, power


def distance(a, b) -> np.ndarray:
    """3-D Euclidean distance between points ``a`` and ``b`` (``(..., 3)``), in cell units."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return np.sqrt(np.sum(d * d, axis=-1))


def path_gain(d, cell_m: float = 1.0, exponent: float = 2.0) -> np.ndarray:
    """Line-of-sight power gain ``|h|^2 = (d * cell_m)^(-n)`` (docs/model.md#channel; the paper's "loss factor -2").

    ``d`` must be positive: a UAV exactly above a ground node at altitude 0 is
    a configuration error, caught when the scenario is loaded.
    """
    d = np.asarray(d, dtype=float)
    if np.any(d <= 0):
        raise ValueError("path_gain needs positive distances (a node coincides with a UAV cell)")
    return power(d * cell_m, -exponent)


def snr(power_w, gain, noise_w) -> np.ndarray:
    """Received signal-to-noise ratio ``P |h|^2 / sigma^2``."""
    return np.asarray(power_w, dtype=float) * np.asarray(gain, dtype=float) / noise_w


def relay_rate(g1, g2) -> np.ndarray:
    """Amplify-and-forward rate of the primary link through the relay (eq:R_PU).

    ``R_PU = 1/2 log2(1 + g1 g2 / (g1 + g2 + 1))`` with ``g1`` the SNR of
    PT -> relay and ``g2`` of relay -> PR (Laneman 2004; equals the paper's
    printed form when sigma^2 = 1). The direct PT -> PR link is 0 (paper).
    The factor 1/2 is the half-duplex first half of the slot.
    """
    g1 = np.asarray(g1, dtype=float)
    g2 = np.asarray(g2, dtype=float)
    return 0.5 * log2(1.0 + g1 * g2 / (g1 + g2 + 1.0))


def time_shares(priority) -> np.ndarray:
    """Share ``lambda_i = p_i / sum_j p_j`` of the sensing half-slot (eq:R_SE).

    ``priority`` holds, along its last axis, the priorities of the regions the
    sensing UAVs serve. If every priority is 0 the half-slot is shared equally.
    """
    p = np.asarray(priority, dtype=float)
    total = p.sum(axis=-1, keepdims=True)
    equal = np.full_like(p, 1.0 / p.shape[-1]) if p.shape[-1] else p
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, p / np.where(total > 0, total, 1.0), equal)


def sensing_rate(share, snr_ec) -> np.ndarray:
    """Rate of a sensing UAV to the emergency centre (eq:R_SE).

    ``R_SE_i = lambda_i / 2 * log2(1 + P_U |h_{U_i,E}|^2 / sigma^2)``; the 1/2
    is the second half of the slot, ``lambda_i`` the UAV's share of it. The
    network's sensing throughput is the sum over sensing UAVs (eq:R_SE_multi).
    """
    return 0.5 * np.asarray(share, dtype=float) * log2(1.0 + np.asarray(snr_ec, dtype=float))


def two_hop_sensing_rate(snr_source, snr_ec) -> np.ndarray:
    """Rate of a sensing UAV that amplifies and forwards a source node's signal to the EC (the authors' code).

    ``1/2 log2(1 + g_S g_E / (g_S + g_E + 1))`` with ``g_S`` the SNR of source -> UAV and ``g_E`` of
    UAV -> EC: the AF rate of eq:R_PU on the sensing link, and no time share, as the authors'
    ``utility_general.singleutil`` computes it for every UAV but the relay (docs/model.md#channel).
    """
    return relay_rate(snr_source, snr_ec)


def sum_throughput(rates, axis=-1) -> np.ndarray:
    """Network sum throughput of a slot, ``sum_i r_i(t)`` (docs/model.md#metrics)."""
    return np.sum(rates, axis=axis)
