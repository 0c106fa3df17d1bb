"""Terrain shadowing: a fixed, spatially correlated log-normal gain on every link of a UAV over a cell.

Buildings and rubble between a hovering UAV and the nodes it talks to attenuate its links by an amount that
depends on where it hovers and changes smoothly from cell to cell. The model (docs/model.md#shadowing) is a
Gaussian random field ``S(x, y)`` in dB over the grid: white Gaussian noise, smoothed by a Gaussian kernel of
standard deviation ``corr_cells`` cells (its correlation length), then centred and scaled so that its mean over
the grid is 0 dB and its standard deviation is ``sigma_db``. A UAV over cell ``(x, y)`` has every link's
``|h|^2`` multiplied by ``10^(S(x, y)/10)``: towards PT, PR, the EC and the two-hop source alike, since the
obstruction is around the UAV's position rather than the far node's.

The field is the terrain's, not the run's: it comes from its own seed, so every run and every scenario seed
fly over the same city, and a learner that memorises it has learned the terrain. With ``sigma_db = 0`` there
is no field and every rate is the free-space one, bit for bit.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from uavsim.physics import rng as streams


def shadowing_db(grid: tuple[int, int], sigma_db: float, corr_cells: float, seed: int) -> np.ndarray:
    """The field ``S`` in dB, ``(L1, L2)``: mean 0 and standard deviation ``sigma_db`` over the grid.

    ``corr_cells = 0`` leaves the noise white (independent cells). The smoothing treats the grid's edges as
    mirrors (``scipy.ndimage``'s ``reflect``), so edge cells are not pulled towards 0 dB. The kernel is cut at
    4 standard deviations (scipy's default) or the grid's longer side, whichever is shorter: a kernel wider than the grid only
    reflects it again, and its cost grows with its width.
    """
    noise = streams.terrain_stream(seed).standard_normal(tuple(grid))
    radius = min(int(4 * corr_cells + 0.5), max(grid))  # scipy's own cut, int(truncate * sigma + 0.5), capped
    field = gaussian_filter(noise, corr_cells, mode="reflect", radius=radius) if corr_cells > 0 else noise
    spread = field.std()
    if sigma_db == 0 or spread == 0:  # a 1x1 grid has no spread to scale
        return np.zeros(tuple(grid))
    return (field - field.mean()) * (sigma_db / spread)


def shadowing_gain(grid: tuple[int, int], sigma_db: float, corr_cells: float, seed: int) -> np.ndarray | None:
    """The linear gain ``10^(S/10)`` on ``|h|^2`` at every cell, ``(L1, L2)``; None when ``sigma_db`` is 0."""
    if sigma_db == 0:
        return None
    return 10.0 ** (shadowing_db(grid, sigma_db, corr_cells, seed) / 10.0)
