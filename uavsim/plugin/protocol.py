"""The plugin protocol: every type a plugin author touches, in one place.

A plugin is a module with :data:`hookimpl`-marked functions (the hooks are
in :mod:`uavsim.plugin.hookspec`). A strategy plugin's ``uavsim_strategies`` returns
:class:`Strategy` objects; ``Strategy.factory(params)`` returns what its
extension point expects. The extension points are declared once, in
:data:`POINTS`: each with the protocol its callable follows
(:class:`PrimaryRegion`, :class:`SensingRegions`, :class:`Relay`,
:class:`SensingAllocation`, :class:`MobilityFactory`, :class:`Reward`), what it
decides and when the engine calls it. :data:`EXTENSION_POINTS`, the message for
a factory that returns something else and the table of the documentation all
derive from that declaration.

Allocation strategies see one lane (one run) at a time and run once per
(re-)allocation. ``mobility`` and ``reward`` see whole batches every slot.

Speed. A mobility agent or a reward may declare a *compiled kernel*: a
module-level ``numba.njit`` function with its fixed leading arguments, as a
:class:`Kernel`. The agent declares it through :meth:`Mobility.kernel`; a
reward strategy's factory returns a :class:`Kernel` instead of a function.
When both are declared, the engine compiles the end of every slot into one
call (:mod:`uavsim.engine.fusion`): the fast path. Without a kernel, the plain
numpy methods run every slot, with the same results, several times slower.
Whatever a strategy returns is checked at the boundary (dtype, shape,
actions in ``0..4``); a wrong one stops the run with one line naming it.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, make_dataclass
from types import MappingProxyType
from typing import Any, Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np
import pluggy

from uavsim.physics.topology import ACTIONS, STAY, Regions, local_cells
from uavsim.plugin.errors import ScenarioError
from uavsim.plugin.params import Key, ParameterSet

PROJECT = "uavsim"
#: Marks a plugin's hook implementations (the hooks are in :mod:`uavsim.plugin.hookspec`).
hookimpl = pluggy.HookimplMarker(PROJECT)

# The actions of a mobility agent (docs/model.md#learning): indices into ``MobilitySpec.available``'s columns.
# One assignment each, so that each carries its own doc comment.
UP = 0  #: The action Up: to y + 1 (a column of ``MobilitySpec.available``).
DOWN = 1  #: The action Down: to y - 1.
LEFT = 2  #: The action Left: to x - 1.
RIGHT = 3  #: The action Right: to x + 1.
assert ACTIONS.index("stay") == STAY and ACTIONS[:4] == ("up", "down", "left", "right")

@dataclass(frozen=True)
class Strategy:
    """A named strategy for one extension point; ``factory(params)`` builds it (see the module doc)."""

    point: str
    name: str
    factory: Callable[[dict], Any]
    description: str
    plugin: str = ""  # filled in by the registry: the plugin that offered it


@dataclass(frozen=True)
class DisasterModel:
    """A named disaster model.

    ``factory(params, regions, rng)`` returns an object with ``priority()``,
    the current priority of every region, float ``(M,)``, and ``step()``,
    which advances the hazard by one step (``disaster.every`` slots) drawing
    from ``rng`` (the run's disaster stream) and returns the new priorities.
    It may also offer ``hazard()``, the hazard on the grid, int ``(L1, L2)``:
    1 where it is active, -1 where it has passed, 0 elsewhere;
    ``run --positions`` records it for ``uavsim animate``.
    """

    name: str
    factory: Callable[..., Any]
    description: str
    plugin: str = ""


@dataclass(frozen=True)
class Situation:
    """What the emergency centre knows when it allocates, for one lane (run).

    Positions are cell coordinates ``(x, y)``; ``energy`` is in joules.
    ``rng`` is the lane's allocation stream: random strategies must draw from
    it and from nothing else, so that a run never depends on other runs.

    ``rates`` is the scenario's rate model (:class:`uavsim.physics.ratemap.RateModel`):
    ``rates.relay_rate(cells)`` is R_PU (eq:R_PU) and
    ``rates.sensing_rate(cells, share)`` is R_SE (eq:R_SE) of a UAV hovering
    over each of ``cells`` (any int ``(..., 2)`` array), unfaded, with the
    nodes where they are now. ``region_cells(r)`` gives every cell of region ``r``.
    """

    region_centres: np.ndarray  # (M, 2) int, centre cell of each region
    region_shape: tuple[int, int]  # (R1, R2) cells
    priority: np.ndarray  # (M,) float >= 0
    positions: np.ndarray  # (N, 2) int, current cell of each UAV
    energy: np.ndarray  # (N,) float, J
    alive: np.ndarray  # (N,) bool
    pt: np.ndarray  # (3,) float: primary transmitter, cell units
    pr: np.ndarray  # (3,) float: primary receiver
    ec: np.ndarray  # (3,) float: emergency centre
    h_uav: float
    flight_cost: float  # Psi_flight, J per hop
    rng: np.random.Generator
    current_region: np.ndarray | None = None  # (N,) int region each UAV serves now (-1: none); None at the start
    rates: Any = None  # uavsim.physics.ratemap.RateModel: the scenario's rates at any cells (eq:R_PU, eq:R_SE)

    def hops(self, uavs, regions) -> np.ndarray:
        """Manhattan hops from each UAV in ``uavs`` to each region centre: int ``(len(uavs), len(regions))``."""
        p = self.positions[np.asarray(uavs)]
        c = self.region_centres[np.asarray(regions)]
        # Coordinate by coordinate: no (k, k, 2) temporary (1,000 UAVs: a third of the time, half the memory).
        return np.abs(p[:, None, 0] - c[None, :, 0]) + np.abs(p[:, None, 1] - c[None, :, 1])

    def region_cells(self, region: int) -> np.ndarray:
        """Every cell of ``region``, int ``(R1*R2, 2)``, in state order (``s = lx * R2 + ly``)."""
        r1, r2 = self.region_shape
        return self.region_centres[region] - np.array([r1 // 2, r2 // 2]) + local_cells(self.region_shape)


class AllocationWeights:
    """The weights of eq:searchsecondary, ``weight[i, j] = E_i - hops_i(regions[j]) * Psi_flight``, built on demand.

    What a ``sensing_allocation`` strategy receives as ``weight``. ``np.asarray(weight)``
    (or ``weight[i, j]``) gives the ``k x k`` matrix, computed once; a strategy that must
    not hold ``k x k`` (10,000 UAVs: 800 MB) reads what it is made of instead:
    ``energy`` (k,) J, ``uav_cells`` (k, 2) and ``region_cells`` (k, 2) int (the UAVs'
    cells and the regions' centres, in the order of ``uavs`` and ``regions``), and
    ``flight_cost``; :meth:`hops` and :meth:`pairs` give chosen entries only, the very
    same numbers as the matrix, bit for bit.
    """

    def __init__(self, energy, uav_cells, region_cells, flight_cost: float) -> None:
        self.energy = np.asarray(energy, dtype=float)
        self.uav_cells = np.asarray(uav_cells, dtype=np.int64).reshape(-1, 2)
        self.region_cells = np.asarray(region_cells, dtype=np.int64).reshape(-1, 2)
        self.flight_cost = float(flight_cost)
        self._matrix = None

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.uav_cells), len(self.region_cells))

    ndim = 2
    dtype = np.dtype(float)

    def __len__(self) -> int:
        return len(self.uav_cells)

    def hops(self, rows, cols) -> np.ndarray:
        """Manhattan hops of the pairs ``(rows[n], cols[n])`` (broadcast), int."""
        p, c = self.uav_cells[np.asarray(rows)], self.region_cells[np.asarray(cols)]
        return np.abs(p[..., 0] - c[..., 0]) + np.abs(p[..., 1] - c[..., 1])

    def pairs(self, rows, cols) -> np.ndarray:
        """``weight[rows[n], cols[n]]`` (broadcast), float: the matrix's entries without the matrix."""
        from uavsim.physics.energy import residual_energy

        return residual_energy(self.energy[np.asarray(rows)], self.hops(rows, cols), self.flight_cost)

    def matrix(self) -> np.ndarray:
        """The ``k x k`` matrix, a new array on every call (the strategy owns it, as before)."""
        return self.pairs(np.arange(len(self))[:, None], np.arange(self.shape[1])[None, :])

    def __array__(self, dtype=None, copy=None):
        m = self.matrix()
        return m if dtype is None else m.astype(dtype, copy=False)

    def __getitem__(self, key):
        # Entry by entry (a plugin's loop): the matrix once, kept for the next reads.
        if self._matrix is None:
            self._matrix = self.matrix()
            self._matrix.flags.writeable = False
        return self._matrix[key]


@dataclass(frozen=True)
class MobilitySpec:
    """What a mobility strategy's factory is given.

    States are cell indices inside a UAV's region, ``0 .. S-1`` with
    ``S = R1 * R2`` and ``s = lx * R2 + ly``.

    ``observer.observe(first, observation="dict", normalize=False)`` gives every UAV of every lane
    what :mod:`uavsim.env` observes now (``first``: at an episode's first slot), batched ``(lanes, uavs, ...)``;
    ``policies`` the :class:`Policy` objects the loaded plugins registered, by name.

    ``rates`` is the rate map the slots read each UAV's rate from (``r_i(t) = rates[lane, i, state]`` in a
    slot it sends; eq:R_PU, eq:R_SE), float ``(lanes, uavs, S)``: a read-only view that stays live (new
    maps after every allocation, the relay's after every fading draw), for strategies that know the
    channel, such as a greedy climb (a learning agent sees only its rewards). None outside a batch.
    """

    lanes: int
    uavs: int
    region_shape: tuple[int, int]  # (R1, R2)
    available: np.ndarray  # bool (S, 5): the actions that stay inside the region
    next_state: np.ndarray  # int64 (S, 5): the state each action reaches
    observer: Any = None  # uavsim.engine.observations.BatchObserver of the batch (None outside a batch)
    policies: Any = field(default_factory=lambda: MappingProxyType({}))  # name -> Policy
    rates: Any = None  # float (lanes, uavs, S), read-only and live: every UAV's rate at every cell of its region


@dataclass(frozen=True)
class Policy:
    """A policy object a plugin registers (``uavsim_policies``), for the mobility strategy ``plugin-policy``.

    ``act(obs)`` takes the observations of ``K`` UAVs (every UAV of every lane of a batch, ``K = lanes * uavs``)
    as :mod:`uavsim.env` builds them with ``observation`` (``"dict"``: ``{"observation": float32 (K, 7),
    "action_mask": int8 (K, 5)}``; ``"box"``: float32 ``(K, 12)``) and ``normalize``, and returns an
    integer action for each, ``(K,)`` in ``0..4`` (one that would leave the region is taken as Stay).
    It is called once per slot; it must be deterministic or draw from its own seeded generator.
    Code only: a policy is registered by a plugin module (``-p``), never named by a data file.
    """

    name: str
    act: Callable[[Any], Any]
    observation: str = "dict"
    normalize: bool = False
    description: str = ""
    plugin: str = ""  # filled in by the registry: the plugin that registered it


@dataclass(frozen=True)
class Kernel:
    """A compiled per-slot function with its fixed leading arguments: ``function(*args, *call_args)``.

    ``function`` must be a module-level ``numba.njit`` function (the engine
    checks this when it builds the strategy). Calling a ``Kernel`` calls the
    function, so the unfused path runs the very same code.
    """

    function: Callable
    args: tuple = ()

    def __call__(self, *call_args):
        return self.function(*self.args, *call_args)


@runtime_checkable
class Mobility(Protocol):
    """A batch of learning agents, one per UAV per lane (what a mobility factory returns).

    Must have: :meth:`allocate`, :meth:`begin_episode`, :meth:`act`, :meth:`learn`.
    May have: :meth:`kernel` (the fast path), :meth:`greedy` (for the best-cell analysis).
    Actions are int64 ``0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY``; the agent must
    only choose actions with ``spec.available[state, action]`` true.
    """

    def allocate(self, region: np.ndarray) -> None:
        """New regions, int ``(lanes, uavs)`` (-1: none), after an allocation."""

    def begin_episode(self, episode: int, streams, steps: int) -> None:
        """Draw what the episode needs from ``streams`` (one numpy generator per lane,
        e.g. ``streams.uniform(steps, uavs)`` -> float ``(lanes, steps, uavs)``)."""

    def act(self, t: int, state: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """Actions int64 ``(lanes, uavs)`` for slot ``t`` from states int64 and ``alive`` bool ``(lanes, uavs)``;
        ignored where not ``alive``."""

    def learn(self, t: int, state, action, reward, next_state, mask) -> None:
        """Learn from slot ``t``'s transitions where ``mask`` (bool) is true; states and actions int64,
        ``reward`` float64, all ``(lanes, uavs)``."""


class MobilityOptions(Protocol):
    """The methods a mobility agent *may* have, beside those of :class:`Mobility`."""

    def kernel(self) -> Kernel | None:
        """The fast path of this episode (called after every :meth:`Mobility.begin_episode`), or None.

        A :class:`Kernel` whose function is called as
        ``function(*args, t, state, action, reward, next_state, mask, alive)``
        (``t`` int, states and actions int64, ``reward`` float64, ``mask`` and
        ``alive`` bool, all ``(lanes, uavs)``): it must do ``learn(t, ...)``
        then ``act(t + 1, next_state, alive)`` and return the int64 actions.
        """

    def greedy(self, state: np.ndarray) -> np.ndarray:
        """The greedy action int64 ``(lanes, uavs)`` in ``state`` (no exploration; for analysis)."""


class MobilityAgent:
    """A mobility agent with a default for every method: subclass it and override what you need.

    As Mesa's ``Agent``: by default every UAV stays where it is (:meth:`act` returns ``STAY``) and
    learns nothing. :meth:`strategy` offers the class as a strategy, so an always-stay plugin is::

        from uavsim import MobilityAgent, hookimpl
        @hookimpl
        def uavsim_strategies(): return [MobilityAgent.strategy("always-stay", "every UAV hovers")]

    ``self.spec`` is the :class:`MobilitySpec`, ``self.params`` the strategy's parameters (its
    ``[plugin.NAME]`` table with the declared defaults), ``self.region`` the regions of the last
    allocation, int ``(lanes, uavs)`` (-1: none). Without :meth:`kernel` the agent runs on the
    plain numpy path (docs/howto/strategy-plugin.md#the-fast-path-declared-and-checked has the compiled one).
    """

    def __init__(self, spec: MobilitySpec, params: dict | None = None) -> None:
        self.spec = spec
        self.params = dict(params or {})
        self.region = np.full((spec.lanes, spec.uavs), -1, dtype=np.int64)
        self._stay = np.full((spec.lanes, spec.uavs), STAY, dtype=np.int64)

    def allocate(self, region: np.ndarray) -> None:
        self.region = region

    def begin_episode(self, episode: int, streams, steps: int) -> None:
        pass

    def act(self, t: int, state: np.ndarray, alive: np.ndarray) -> np.ndarray:
        return self._stay

    def learn(self, t: int, state, action, reward, next_state, mask) -> None:
        pass

    def greedy(self, state: np.ndarray) -> np.ndarray:
        return np.full(np.shape(state), STAY, dtype=np.int64)

    @classmethod
    def strategy(cls, name: str, description: str = "") -> "Strategy":
        """This class as the mobility strategy ``name``: each batch gets ``cls(spec, params)``."""
        doc = description or (cls.__doc__ or "").strip().split("\n")[0] or f"{cls.__name__} agents"
        return Strategy("mobility", name, _AgentFactory(cls), doc)


@dataclass(frozen=True)
class _AgentFactory:
    """``factory(params) -> (spec -> agent)`` for a :class:`MobilityAgent` subclass."""

    cls: type

    def __call__(self, params: dict):
        return lambda spec: self.cls(spec, params)


#: Methods every mobility agent must have.
MOBILITY_METHODS = ("allocate", "begin_episode", "act", "learn")
#: Methods a mobility agent may have.
MOBILITY_OPTIONAL = ("kernel", "greedy")


# -- the extension points ---------------------------------------------------------------------------
# What ``Strategy.factory(params)`` returns at each point is a callable following one of these protocols
# (their parameter names are the ones the messages and the documentation show).


class PrimaryRegion(Protocol):
    """The region whose centre the relay serves (eq:searchprimary's region), seen by one lane at a time."""

    def __call__(self, situation: Situation) -> int: ...


class SensingRegions(Protocol):
    """The ``count`` regions the sensing UAVs will serve: distinct, and not ``primary``."""

    def __call__(self, situation: Situation, primary: int, count: int) -> Sequence[int]: ...


class Relay(Protocol):
    """The UAV that relays for the primary network (eq:searchprimary)."""

    def __call__(self, situation: Situation, primary: int) -> int: ...


class SensingAllocation(Protocol):
    """A region (an element of ``regions``) for each UAV of ``uavs``, all distinct; ``weight[i, j] =
    E_i - hops_i(regions[j]) * Psi_flight`` (eq:searchsecondary, an :class:`AllocationWeights`)."""

    def __call__(self, situation: Situation, uavs: np.ndarray, regions: np.ndarray,
                 weight: AllocationWeights) -> Sequence[int]: ...


class MobilityFactory(Protocol):
    """The batch's learning agents, one per UAV per lane: an object with the methods of :class:`Mobility`
    (and may be of :class:`MobilityOptions`), built for every batch."""

    def __call__(self, spec: MobilitySpec) -> Mobility: ...


class Reward(Protocol):
    """The per-slot reward (eq:reward), float64 ``(lanes, uavs)``, from ``rate``/``previous_rate`` float64 and
    ``moved`` bool, all ``(lanes, uavs)``. A :class:`Kernel` is its compiled form. A reward with memory through
    an episode (the best rate so far) is instead an object whose ``begin_episode(lanes, uavs)``, called at every
    episode's start, returns the episode's reward (a function or a :class:`Kernel` binding fresh arrays)."""

    def __call__(self, rate: np.ndarray, previous_rate: np.ndarray, moved: np.ndarray) -> np.ndarray: ...


class ExtensionPoint(NamedTuple):
    """One extension point of :data:`POINTS`."""

    protocol: type  # what factory(params) returns follows it (its __call__'s parameters are the names shown)
    result: str  # the callable's result, in words
    decides: str  # what a strategy for the point decides
    called: str  # when the engine calls the callable
    otherwise: str = ""  # what else factory(params) may return, said after the callable

    @property
    def call(self) -> str:
        """The callable as the messages and the documentation write it: ``f(situation, primary) -> UAV``."""
        names = [n for n in inspect.signature(self.protocol.__call__).parameters if n != "self"]
        return f"f({', '.join(names)}) -> {self.result}"

    @property
    def returns(self) -> str:
        """What ``factory(params)`` must return, the end of the message when it returns something else."""
        return f"it must return {self.call}{self.otherwise}"


#: The extension points, declared once: name -> :class:`ExtensionPoint`. :data:`EXTENSION_POINTS`, the
#: registry's check of what a factory returns (:data:`uavsim.plugin.registry.FACTORY_RETURNS`) and the
#: table of the documentation derive from it; a new point is one entry here.
POINTS: dict[str, ExtensionPoint] = {
    "primary_region": ExtensionPoint(PrimaryRegion, "region", "region served by the relay UAV",
                                     "once per allocation, per run"),
    "sensing_regions": ExtensionPoint(SensingRegions, "regions", "regions served by the sensing UAVs",
                                      "once per allocation, per run"),
    "relay": ExtensionPoint(Relay, "UAV", "UAV that relays for the primary network", "once per allocation, per run"),
    "sensing_allocation": ExtensionPoint(SensingAllocation, "regions", "assignment of sensing UAVs to sensing regions",
                                         "once per allocation, per run"),
    "mobility": ExtensionPoint(MobilityFactory, "agent", "movement of each UAV inside its region (one agent per UAV)",
                               "once per batch; the agent's methods every slot, whole batch",
                               " (an agent class itself, e.g. `lambda params: MyAgent`, or MyAgent.strategy(name) "
                               "for a uavsim.MobilityAgent)"),
    "reward": ExtensionPoint(Reward, "rewards", "per-slot reward from rates and moves", "every slot, whole batch",
                             ", or a uavsim.Kernel, or an object with begin_episode(lanes, uavs) returning one of "
                             "these"),
}


def decided(points: Mapping[str, ExtensionPoint]) -> dict[str, str]:
    """``{point: what its strategy decides}`` of a declaration such as :data:`POINTS`."""
    return {name: p.decides for name, p in points.items()}


#: Every extension point a strategy can serve: name -> what the strategy decides (from :data:`POINTS`).
EXTENSION_POINTS: dict[str, str] = decided(POINTS)


def read_only(a: np.ndarray) -> np.ndarray:
    """A view of ``a`` that cannot be written through."""
    v = a.view()
    v.flags.writeable = False
    return v


@runtime_checkable
class BatchView(Protocol):
    """What an observer hook may read of the batch being simulated (``batch`` in the hooks).

    Arrays are read-only views of the live buffers, ``(lanes, uavs)`` unless
    stated, valid during the call: copy what you keep. The same view object is
    passed for the whole life of a batch, so ``batch is previous`` tells a new
    batch from the last one. The engine implements this protocol
    (:class:`uavsim.engine.batchview.LiveBatchView`); a plugin relies only on what it declares.
    """

    # -- fixed for the batch --
    @property
    def label(self) -> str:
        """The mode label of the rows (``"0"`` .. or ``"custom"``)."""

    @property
    def runs(self) -> tuple[int, ...]:
        """The run index of every lane."""

    @property
    def lanes(self) -> int:
        """Lanes (runs) simulated together in this batch."""

    @property
    def uavs(self) -> int:
        """UAV columns, joiners included (inactive until they join)."""

    @property
    def steps(self) -> int:
        """Slots per episode."""

    @property
    def scenario(self) -> Any:
        """The resolved scenario, frozen and read by attribute (``scenario.world.grid``; ``to_dict()`` for the
        plain dict): docs/guide/scenarios.md#the-scenario-object."""

    @property
    def regions(self) -> Regions:
        """The region geometry (:class:`uavsim.physics.topology.Regions`)."""

    @property
    def start_cells(self) -> np.ndarray:
        """int ``(N0, 2)``: where the initial UAVs stood before the first allocation."""

    @property
    def available(self) -> np.ndarray:
        """bool ``(S, 5)``: the actions that stay inside a region."""

    @property
    def next_state(self) -> np.ndarray:
        """int64 ``(S, 5)``: the state each action reaches."""

    @property
    def greedy(self) -> Callable[[np.ndarray], np.ndarray] | None:
        """The mobility agent's ``greedy(state)``, or None if it has none."""

    @property
    def hazards(self) -> list:
        """Every lane's disaster ``hazard()`` function, where the disaster model offers one."""

    # -- the emergency centre's state --
    @property
    def allocations(self) -> tuple:
        """The current :class:`uavsim.engine.emergency_centre.Allocation` of every lane."""

    @property
    def region(self) -> np.ndarray:
        """int: the region each UAV serves (-1: none)."""

    @property
    def relay(self) -> np.ndarray:
        """int ``(lanes,)``: the relay UAV of every lane (-1: none)."""

    @property
    def is_relay(self) -> np.ndarray:
        """bool: whether the UAV relays."""

    @property
    def home(self) -> np.ndarray:
        """int ``(lanes, uavs, 2)``: the cell of a UAV without a region (and the allocation's target cells)."""

    @property
    def joined(self) -> np.ndarray:
        """bool: whether the UAV has joined the fleet (a dynamic scenario's ``uav_join`` adds UAVs later)."""

    @property
    def failed(self) -> np.ndarray:
        """bool: whether the UAV failed for good (a ``uav_failure`` event)."""

    @property
    def priority(self) -> np.ndarray:
        """float ``(lanes, M)``: every region's priority."""

    @property
    def nodes(self) -> list:
        """Every lane's ``{"pt", "pr", "ec"}`` positions, float ``(3,)`` each (copies)."""

    @property
    def maps(self) -> np.ndarray:
        """float ``(lanes, uavs, S)``: every UAV's rate at every cell of its region (eq:R_PU, eq:R_SE)."""

    @property
    def start_state(self) -> np.ndarray:
        """int64: each UAV's state at an episode's start."""

    # -- live, slot by slot --
    @property
    def state(self) -> np.ndarray:
        """int64: each UAV's cell state in its region."""

    @property
    def energy(self) -> np.ndarray:
        """float64: each UAV's energy, J."""

    @property
    def alive(self) -> np.ndarray:
        """bool: whether the UAV takes part in the slot (it has a task and energy, and has not failed)."""

    @property
    def flight(self) -> np.ndarray:
        """int64: slots each UAV still flies to a new region (0: arrived)."""


@dataclass(frozen=True)
class SlotView:
    """A look at one slot, for ``uavsim_slot_end`` observers; arrays ``(lanes, uavs)``.

    The arrays are views of the batch's live buffers, valid during the call
    only: copy what you keep.
    """

    time: float
    slot: int
    state: np.ndarray  # int64: cell state after the slot's move
    action: np.ndarray  # int64
    moved: np.ndarray  # bool
    sent: np.ndarray  # bool
    rate: np.ndarray  # float64: r_i(t), bit/s/Hz
    reward: np.ndarray  # float64
    energy: np.ndarray  # float64: J, after the slot
    alive: np.ndarray  # bool


class Metric(NamedTuple):
    """One per-UAV field of :class:`EpisodeRecord`, arrays ``(lanes, uavs)``."""

    name: str  # the record's attribute
    kind: str  # "int", "float" or "bool": how it is written
    row: str | None  # the LAYOUT row (uavsim.engine.slotkernels) it is copied from at the episode's end, or None: derived
    csv: bool  # whether it is a column of episodes.csv (named ``name``, in this order)
    doc: str


#: The per-UAV episode metrics (docs/model.md#metrics), declared once: :class:`EpisodeRecord`'s fields,
#: the ``episodes.csv`` columns after ``mode, run, episode, uav, role`` and how
#: :func:`uavsim.engine.metrics.episode_record` fills them all come from this table. A metric the
#: slot kernels sum in a LAYOUT row is one entry here with ``row`` set.
EPISODE_METRICS = (
    Metric("is_relay", "bool", "is_relay", False, "whether the UAV relays"),
    Metric("region", "int", None, True, "the allocated region, -1 if none"),
    Metric("throughput", "float", "throughput", True, "sum_t r_i(t)"),
    Metric("reward", "float", "reward", True, "sum_t reward_i(t)"),
    Metric("moves", "int", "moves", True, "actions other than Stay that were carried out"),
    Metric("transmissions", "int", "transmissions", True, "slots in which the UAV was alive and sent"),
    Metric("energy_start", "float", None, True, "J, post-allocation energy"),
    Metric("energy_75", "float", None, True, "J, after slot floor(0.75 T)"),
    Metric("energy_end", "float", "energy", True, "J"),
    Metric("consumption_rate", "float", None, True, "(energy_start - energy_75) over floor(0.75 T) slots "
           "(metrics.consumption = 'per-slot', the default) or over the lifetime ('per-lifetime')"),
    Metric("lifetime", "int", None, True, "transmissions + floor(energy_end / psi_tx) (metrics.lifetime = "
           "'transmissions', the default), or the first slot of the episode's lowest energy + trunc(that energy / "
           "psi_tx) - 1, at least 0 ('energy-minimum'); docs/model.md#metrics"),
)

#: Aggregates of one episode (docs/model.md#metrics): ``runs`` (int (lanes,): run index of each lane),
#: ``episode``, one array ``(lanes, uavs)`` per entry of :data:`EPISODE_METRICS`, and
#: ``failed`` (bool: UAVs failed for good in dynamic scenarios, or None).
EpisodeRecord = make_dataclass(
    "EpisodeRecord",
    [("runs", np.ndarray), ("episode", int), *((m.name, np.ndarray) for m in EPISODE_METRICS),
     ("failed", "np.ndarray | None", field(default=None))],
    frozen=True,
)
EpisodeRecord.__module__ = __name__  # make_dataclass would name its caller's caller (Python 3.11): pickles need this
EpisodeRecord.__doc__ = "Aggregates of one episode (docs/model.md#metrics), arrays ``(lanes, uavs)``: " + "; ".join(
    f"{m.name} ({m.kind}): {m.doc}" for m in EPISODE_METRICS) + "; failed (bool or None): UAVs failed for good."


__all__ = [
    "BatchView", "DOWN", "EXTENSION_POINTS", "ExtensionPoint", "MobilityFactory", "POINTS", "PrimaryRegion", "Relay",
    "Reward", "SensingAllocation", "SensingRegions", "LEFT", "MOBILITY_METHODS", "MOBILITY_OPTIONAL", "RIGHT", "STAY", "UP",
    "DisasterModel", "EPISODE_METRICS", "EpisodeRecord", "Metric", "Kernel", "Key", "Mobility", "MobilityOptions", "MobilitySpec", "ParameterSet", "ScenarioError",
    "Policy", "Situation", "SlotView", "Strategy", "hookimpl",
]
