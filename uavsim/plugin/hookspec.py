"""The hooks of uavsim: every strategy and every observer goes through these.

Built-in strategies (``plugins/``, installed as ``uavsim_plugins``) implement
exactly these hooks and are found through the same entry-point group
(``uavsim``) as a third-party plugin. The engine never names a strategy: it asks
the registered plugins which strategies exist and which mode presets they
offer, then calls the ones the scenario chose.

Two kinds of hooks:

* registration hooks (``uavsim_strategies``, ``uavsim_modes``,
  ``uavsim_disaster_models``, ``uavsim_addparameters``) declare what a plugin
  offers; they are called once per plugin manager;
* observation hooks (``uavsim_configure``, ``uavsim_allocation``,
  ``uavsim_episode_start``, ``uavsim_slot_end``, ``uavsim_uav_depleted``,
  ``uavsim_episode_end``) let collectors watch a simulation without changing
  it. ``uavsim_slot_end`` is only called when some plugin implements it, so an
  unused trace costs nothing.

All array arguments are batched over *lanes* (independent runs computed
together): shape ``(lanes, uavs)`` unless stated otherwise.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

from pathlib import Path

import numpy as np

from uavsim.plugin.params import ParameterSet
from uavsim.plugin.protocol import PROJECT, BatchView, DisasterModel, EpisodeRecord, SlotView, Strategy, hookimpl  # noqa: F401

if TYPE_CHECKING:  # the engine's results (importing them here would load numba)
    from uavsim.io.results import Results

hookspec = pluggy.HookspecMarker(PROJECT)


@hookspec
def uavsim_strategies() -> "list[Strategy]":
    """Return a list of :class:`uavsim.plugin.protocol.Strategy` this plugin offers.

    Each strategy names its extension point (one of
    :data:`uavsim.plugin.protocol.EXTENSION_POINTS`), a name unique within that point,
    a factory and a one-line description. The factory is called with the
    strategy's parameters (``dict``) and returns the callable or object the
    extension point expects (see :mod:`uavsim.plugin.protocol`).
    """


@hookspec
def uavsim_policies() -> "list[Policy]":
    """Return a list of :class:`uavsim.plugin.protocol.Policy` objects this plugin registers.

    The mobility strategy ``plugin-policy`` (mode 6: the proposed allocation with it) calls the one
    named by ``plugin.plugin-policy.name`` on the observations of :mod:`uavsim.env`, batched over lanes.
    Names are unique across plugins.
    """


@hookspec
def uavsim_modes() -> "dict[int, dict[str, str]]":
    """Return a ``dict`` mapping a mode number to a preset of strategy names.

    A preset maps every extension point to a strategy name, e.g.
    ``{0: {"primary_region": "nearest-receiver", ...}}``. Two plugins may not
    define the same mode number.
    """


@hookspec
def uavsim_disaster_models() -> "list[DisasterModel]":
    """Return a list of :class:`uavsim.plugin.protocol.DisasterModel` this plugin offers.

    A disaster model evolves a hazard on the grid and sets every region's
    priority from it; the scenario's ``disaster.model`` names the one in force.
    """


@hookspec
def uavsim_addparameters(parameters: "ParameterSet") -> None:
    """Declare the scenario keys of this plugin's strategies, as pytest's ``pytest_addoption`` declares options.

    Call ``parameters.add(owner, name, kind, default, doc, low=..., high=...)``
    (:meth:`uavsim.plugin.params.ParameterSet.add`) once per key. ``owner`` is the
    strategy or disaster model the key belongs to: its table is
    ``[plugin.<owner>]``. ``kind`` is ``int``, ``float``, ``str``, ``bool``,
    ``floats``, ``strings``, ``cells``, ``vector`` or ``point``; every number
    needs ``low`` and ``high`` (``low_open``/``high_open`` make them strict,
    ``interval=True`` quotes the whole interval in messages, ``zero_or_low``
    also allows 0). ``doc`` is one line. ``relation(value, table)`` checks a
    key against the others of its table (return a reason, or None), e.g.
    ``lambda v, t: None if v <= t["epsilon"] else "must not exceed epsilon"``.
    ``shared="learning"`` also accepts the key in the core ``[learning]``
    table. ``validate`` then checks every ``[plugin.<owner>]`` key exactly
    like a core key, refuses undeclared ones ("did you mean"), and the
    strategy's factory receives the declared defaults filled in.
    ``uavsim plugins`` lists the declarations.
    """


@hookspec
def uavsim_episode_columns() -> dict:
    """Return columns to add to ``episodes.csv``, after the core ones: ``{name: f(record, batch)}``.

    ``f`` gets the episode's :class:`uavsim.plugin.protocol.EpisodeRecord` and the
    :class:`uavsim.plugin.protocol.BatchView`, and returns one value per UAV, an int or
    float array ``(lanes, uavs)``. The values travel with the rows: they are in
    the checkpoints, so ``--resume`` and ``--jobs`` keep them, and they are
    written atomically with the rest of the file. Names must be new.
    """


@hookspec
def uavsim_write_outputs(out: Path, results: "Results", scenario) -> "list[str]":
    """The run has written its own outputs into ``out`` (a :class:`pathlib.Path`): write yours.

    ``results`` (:class:`uavsim.io.results.Results`) holds every run's rows,
    those of a resumed run included, by column (``results.values(name)``,
    ``results.column(name, mode)``, ``results.frame()``; ``results.rows`` builds
    row tuples, slowly); ``scenario`` is the resolved scenario
    (a ``dict``). Write with :mod:`uavsim.io.atomic` (``atomic_write``,
    ``atomic_write_text``, ``atomic_savez``) so that an interrupted command
    never leaves half a file, and return the names of the files written
    (relative to ``out``): ``manifest.json`` lists them. Called by
    ``uavsim run`` and ``uavsim compare`` only.
    """


@hookspec
def uavsim_configure(scenario, source: str) -> None:
    """Called once with the fully resolved scenario before any run: a frozen object read by attribute
    (``scenario.world.grid``, ``scenario.plugin.table(NAME).key``; docs/guide/scenarios.md#the-scenario-object).

    ``source`` names where the scenario came from (a file name, ``<dict>``).
    Raise :class:`uavsim.ScenarioError` (``source``, key, reason) to
    refuse a scenario whose plugin-specific settings (``plugin.<name>``) are
    invalid.
    """


@hookspec
def uavsim_allocation(batch: "BatchView", time: float, allocations: list) -> None:
    """The emergency centre has (re-)allocated tasks and regions.

    ``batch`` is a read-only :class:`uavsim.plugin.protocol.BatchView` of the batch, ``time`` the
    simulation time, ``allocations`` a list of :class:`uavsim.engine.emergency_centre.Allocation`:
    one per lane at time 0, and one for each lane allocated again later (in
    dynamic scenarios). ``batch.allocations[lane]`` always holds a lane's current one.
    """


@hookspec
def uavsim_episode_start(batch: "BatchView", episode: int) -> None:
    """An episode starts: every UAV is back at its post-allocation cell and energy."""


@hookspec
def uavsim_slot_end(batch: "BatchView", slot: "SlotView") -> None:
    """A slot has ended. ``slot`` is a :class:`uavsim.plugin.protocol.SlotView` (read-only arrays ``(lanes, uavs)``).

    Only called when at least one plugin implements it (per-slot traces).
    """


@hookspec
def uavsim_uav_depleted(batch: "BatchView", time: float, lanes: np.ndarray, uavs: np.ndarray) -> None:
    """Battery depletion: the UAVs ``uavs[k]`` of lanes ``lanes[k]`` died at ``time`` (int64 ``(k,)`` each)."""


@hookspec
def uavsim_episode_end(batch: "BatchView", episode: int, record: "EpisodeRecord") -> None:
    """An episode has ended. ``record`` is a :class:`uavsim.plugin.protocol.EpisodeRecord`
    with the per-UAV aggregates of docs/model.md#metrics, arrays of shape ``(lanes, uavs)``.
    """
