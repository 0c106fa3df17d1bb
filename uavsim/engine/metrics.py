"""Per-episode metrics (docs/model.md#metrics): the record of an episode from the batch's stacks.

The engine hands each record to its results sink, then to the observers
(``uavsim_episode_end``), which see it but cannot change what is written.
"""

from __future__ import annotations

import numpy as np

from uavsim.io.columns import COLUMNS, CSV_METRICS  # noqa: F401 (the columns are the results table's)
from uavsim.physics import energy as en
from uavsim.plugin.protocol import EPISODE_METRICS, EpisodeRecord


def episode_columns(hook) -> dict:
    """The columns observer plugins add to ``episodes.csv`` (``uavsim_episode_columns``), in plugin order."""
    out: dict = {}
    for declared in reversed(hook.uavsim_episode_columns()):  # pluggy calls the last registered first
        for name, fn in dict(declared).items():
            if name in COLUMNS or name in out or not isinstance(name, str) or not callable(fn):
                raise ValueError(f"episode column {name!r} is declared twice, is a core column, or has no function")
            out[name] = fn
    return out


def column_values(name: str, values, lanes: int, uavs: int) -> np.ndarray:
    """A plugin column's values for the rows of one episode, ``(lanes, uavs)``, checked."""
    arr = np.asarray(values)
    if arr.shape != (lanes, uavs) or arr.dtype.kind not in "iuf":
        raise ValueError(f"episode column {name!r} gave {arr.dtype} values of shape {arr.shape}; "
                         f"expected numbers of shape (lanes, uavs) = {(lanes, uavs)}")
    return arr


def slots_75(steps: int) -> int:
    """The slot after which ``energy_75`` is read: ``floor(0.75 T)``."""
    return int(np.floor(0.75 * steps))


#: The scenario's ``[metrics]`` rules when none are given: the model's (docs/model.md#metrics).
DEFAULT_RULES = {"consumption": "per-slot", "lifetime": "transmissions"}


def episode_record(runs, episode: int, rows: dict, energy_start, region, steps: int, tx_cost: float,
                   failed=None, rules: dict | None = None) -> EpisodeRecord:
    """The record of an episode from the batch's per-UAV rows (``SlotState.rows``, by LAYOUT name), copied.

    Metrics with a LAYOUT row are copied from it; the derived ones are computed here, the lifetime and
    the consumption rate by the scenario's ``[metrics]`` ``rules`` (docs/model.md#metrics)."""
    rules = {**DEFAULT_RULES, **(rules or {})}
    k = slots_75(steps)
    values = {m.name: rows[m.row].copy() for m in EPISODE_METRICS if m.row is not None}
    values["region"] = region.copy()
    values["energy_start"] = energy_start.copy()
    values["energy_75"] = rows["energy_75"].copy() if k > 0 else energy_start.copy()
    if rules["lifetime"] == "energy-minimum":  # the authors' sensorsimulation.py, lines 359-363
        values["lifetime"] = en.lifetime_energy_minimum(rows["min_slot"], rows["energy_min"], tx_cost)
    else:
        values["lifetime"] = en.lifetime(values["transmissions"], values["energy_end"], tx_cost)
    if rules["consumption"] == "per-lifetime":  # the paper's text; the authors' sensorsimulation.py, 610-612, 648-662
        values["consumption_rate"] = en.consumption_rate_per_lifetime(energy_start, values["energy_75"],
                                                                     values["lifetime"])
    else:
        values["consumption_rate"] = en.consumption_rate(energy_start, values["energy_75"], k)
    return EpisodeRecord(runs=np.asarray(runs), episode=episode, failed=None if failed is None else failed.copy(),
                         **values)
