"""The world: grid, regions, fixed nodes and the UAVs' initial draw (docs/model.md#world).

Cells are ``(x, y)`` with ``0 <= x < L1``, ``0 <= y < L2``. Regions are the
``Mx x My`` equal rectangles of ``R1 x R2`` cells, numbered ``m = i * My + j``
for the region in column ``i`` (x) and row ``j`` (y). Inside a region a cell
is a learning *state* ``s = lx * R2 + ly`` with local coordinates
``(lx, ly)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.physics.channel import distance

#: The actions (docs/model.md#learning): Up (y+1), Down (y-1), Left (x-1), Right (x+1), Stay.
ACTIONS = ("up", "down", "left", "right", "stay")
STAY = 4  #: The action Stay: the UAV keeps its cell.
_STEP = np.array([[0, 1], [0, -1], [-1, 0], [1, 0], [0, 0]])


@dataclass(frozen=True)
class Regions:
    """The partition of an ``L1 x L2`` grid into ``Mx x My`` regions."""

    grid: tuple[int, int]
    split: tuple[int, int]

    @property
    def shape(self) -> tuple[int, int]:
        """Region size ``(R1, R2)`` in cells."""
        return self.grid[0] // self.split[0], self.grid[1] // self.split[1]

    @property
    def count(self) -> int:
        return self.split[0] * self.split[1]

    @property
    def states(self) -> int:
        r1, r2 = self.shape
        return r1 * r2

    def origins(self) -> np.ndarray:
        """Lower-left cell of every region, ``(M, 2)``."""
        r1, r2 = self.shape
        i, j = np.divmod(np.arange(self.count), self.split[1])
        return np.stack([i * r1, j * r2], axis=1)

    def centres(self) -> np.ndarray:
        """Centre cell ``(i*R1 + R1//2, j*R2 + R2//2)`` of every region, ``(M, 2)``."""
        r1, r2 = self.shape
        return self.origins() + np.array([r1 // 2, r2 // 2])

    def region_of(self, cells) -> np.ndarray:
        """Region index of cells ``(..., 2)``."""
        cells = np.asarray(cells)
        r1, r2 = self.shape
        return (cells[..., 0] // r1) * self.split[1] + cells[..., 1] // r2

    def cells(self, region: int) -> np.ndarray:
        """All cells of ``region`` in state order, ``(R1*R2, 2)``."""
        return self.origins()[region] + local_cells(self.shape)


def local_cells(shape: tuple[int, int]) -> np.ndarray:
    """Local coordinates of every state ``s = lx * R2 + ly``, ``(R1*R2, 2)``."""
    r1, r2 = shape
    lx, ly = np.divmod(np.arange(r1 * r2), r2)
    return np.stack([lx, ly], axis=1)


def state_of(local, shape: tuple[int, int]) -> np.ndarray:
    """State index of local coordinates ``(..., 2)``."""
    local = np.asarray(local)
    return local[..., 0] * shape[1] + local[..., 1]


def action_tables(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(available, next_state)``, both ``(R1*R2, 5)``.

    ``available[s, a]`` is false where action ``a`` would leave the region;
    such actions are never chosen and are left out of ``max_a' Q(s', a')``
    (docs/model.md#learning). ``next_state[s, a]`` is ``s`` itself for unavailable actions.
    """
    r1, r2 = shape
    loc = local_cells(shape)
    dest = loc[:, None, :] + _STEP[None, :, :]
    available = (dest[..., 0] >= 0) & (dest[..., 0] < r1) & (dest[..., 1] >= 0) & (dest[..., 1] < r2)
    nxt = np.where(available, state_of(np.clip(dest, 0, [r1 - 1, r2 - 1]), shape), np.arange(r1 * r2)[:, None])
    return available, nxt.astype(np.int64)


def cell_points(cells, h_uav: float) -> np.ndarray:
    """3-D points of UAVs hovering over ``cells`` at altitude ``h_uav``."""
    cells = np.asarray(cells, dtype=float)
    return np.concatenate([cells, np.full(cells.shape[:-1] + (1,), float(h_uav))], axis=-1)


def default_nodes(grid: tuple[int, int], h_uav: float) -> dict[str, np.ndarray]:
    """PT, PR and EC where the authors' code puts them (docs/model.md#world)."""
    l1, l2 = grid
    return {
        "pt": np.array([0.0, l2 / 2, 0.0]),
        "pr": np.array([3 * l1 / 4, l2 / 2, 0.0]),
        "ec": np.array([l1 + 1.0, l2 / 2, float(h_uav)]),
    }


def random_nodes(grid: tuple[int, int], h_uav: float, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """PT and PR on random ground points, EC at random above the grid at ``h_uav``."""
    l1, l2 = grid
    pts = rng.uniform([0, 0], [l1, l2], size=(3, 2))
    return {
        "pt": np.array([pts[0, 0], pts[0, 1], 0.0]),
        "pr": np.array([pts[1, 0], pts[1, 1], 0.0]),
        "ec": np.array([pts[2, 0], pts[2, 1], float(h_uav)]),
    }


def draw_fleet(grid, count: int, energy_range, rng: np.random.Generator):
    """Initial UAV cells (uniform over the grid) and energies ``U[E_min, E_max]``."""
    cells = np.stack([rng.integers(0, grid[0], count), rng.integers(0, grid[1], count)], axis=1)
    energy = rng.uniform(energy_range[0], energy_range[1], count)
    return cells.astype(np.int64), energy


def ec_priority(regions: Regions, ec, h_uav: float) -> np.ndarray:
    """Default priority: closeness of each region's centre to the EC, ``p = 1 / distance``
    (docs/model.md#priority)."""
    return 1.0 / distance(cell_points(regions.centres(), h_uav), ec)
