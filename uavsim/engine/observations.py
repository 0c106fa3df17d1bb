"""What an agent observes of the engine's arrays: one builder for the env, the vector env and policy strategies.

Per UAV, seven fields (:data:`FIELDS`) and an action mask of five. The fields
are read from the batch's stacks by one compiled call (:func:`observe`), for
every lane at once. Two options shape what a learner gets:

* ``normalize``: every field mapped into [0, 1] with finite bounds
  (:func:`show`): ``cell``, ``x``, ``y``, ``role``,
  ``region`` and ``energy`` linearly between their bounds (``region`` -1, no
  region, is 0); ``rate`` squashed as ``r / (r + RATE_SCALE)``, which keeps
  its order and needs no bound the physics does not give (a faded rate has none);
* ``observation="box"``: the fields and the mask in one float32 ``Box`` of 12
  (the mask's five 0/1 entries last), for libraries that take one array
  (SuperSuit's black death, Stable-Baselines3's ``MlpPolicy``); ``"dict"``
  keeps ``{"observation", "action_mask"}`` (TorchRL, RLlib).

The kernels take their arrays in bundles (numba structrefs, as
:class:`uavsim.engine.slotkernels.SlotArrays`), each made once and changed in place:
:class:`ObservedArrays` (a batch's arrays and an observer's buffers, made by
:class:`Reader`), :class:`ShownArrays` (an :class:`ObservationModel`'s tables) and
:class:`StepArrays` (the vector env's outputs of a step).
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from uavsim.engine import slotkernels
from uavsim.physics.topology import STAY, action_tables, local_cells
from uavsim.scenario.schema import Scenario

#: The entries of an agent's ``observation`` vector, in order.
FIELDS = ("cell", "x", "y", "role", "region", "energy", "rate")
# ``role``'s values, one assignment each so that each carries its own doc comment.
SENSING = 0  #: ``role`` of a sensing UAV.
RELAY = 1  #: ``role`` of the relay UAV.
NO_TASK = 2  #: ``role`` of a UAV without a task (waiting to join, or for a task).
#: The rate, bit/s/Hz, that a normalised observation shows as 0.5 (``r / (r + RATE_SCALE)``): about a
#: sensing UAV's rate on the default scenario (10,000 bit/s/Hz per 600-slot episode over 4 UAVs).
RATE_SCALE = 4.0
#: The observation formats.
FORMATS = ("dict", "box")
MASK = 5


@structref.register
class ObservedArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ObservedArrays(structref.StructRefProxy):
    """What :func:`observe` reads (a batch's arrays) and writes (an observer's buffers), bound once per batch."""


@structref.register
class ShownArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ShownArrays(structref.StructRefProxy):
    """An :class:`ObservationModel`'s tables, as :func:`show` reads them."""


@structref.register
class StepArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class StepArrays(structref.StructRefProxy):
    """What :func:`settle` reads and writes: the observer's and the model's bundles, ``ended`` and the vector env's
    outputs of a step (the env hands out copies). One bundle, so that a step's call unboxes one object."""


#: Each bundle's fields, in the order numba stores them: name -> what it holds. Arrays are ``(lanes, uavs)``
#: unless said.
OBSERVED = {
    "F": "the batch's float stack (uavsim.engine.slotkernels.LAYOUT)", "B": "its bool stack", "I": "its int stack",
    "region": "each UAV's region, -1 without one", "relay": "(lanes,) each lane's relay, -1 without one",
    "joined": "bool: the UAV has joined", "failed": "bool: the UAV has failed for good",
    "local": "(cells, 2) int: a cell's (x, y) inside its region", "stay_row": "the masks' row of Stay only (int)",
    "obs": "float32 (lanes, uavs, 7): the raw fields (written)",
    "mask_row": "int: each UAV's row of the masks (written)",
    "present": "bool: live agents (written)", "rewards": "float: the settled rewards (written)",
}
SHOWN = {
    "masks": "int8 (cells + 1, 5): every action mask an agent can have", "stay_row": "the row of Stay only (int)",
    "low": "float32 (7,): the raw fields' lower bounds", "span": "float32 (6,): the linear fields' spans",
    "normalize": "map the fields into [0, 1] (bool)",
}
STEP = {
    "observed": "the ObservedArrays that observe() wrote", "shown": "the model's ShownArrays",
    "ended": "bool: terminated this episode (in/out)", "fields": "float32 (lanes, uavs, 7): the observations",
    "mask": "(lanes, uavs, 5): the action masks", "rewards": "float32", "terminations": "bool", "truncations": "bool",
    "active": "bool: an agent now", "learnt": "bool: the reward is one the UAV learnt from",
}
structref.define_proxy(ObservedArrays, ObservedArraysType, list(OBSERVED))
structref.define_proxy(ShownArrays, ShownArraysType, list(SHOWN))
structref.define_proxy(StepArrays, StepArraysType, list(STEP))


@numba.njit(cache=True)
def _new_observed(*fields):
    return ObservedArrays(*fields)


@numba.njit(cache=True)
def _new_shown(*fields):
    return ShownArrays(*fields)


@numba.njit(cache=True)
def _new_step(*fields):
    return StepArrays(*fields)


def _bundle(new, names: dict, fields: dict):
    """``new(*fields)`` in the order of ``names``, the fields given by name (the arrays themselves, never copies)."""
    if set(fields) != set(names):
        raise TypeError(f"a bundle needs exactly {', '.join(names)}; got {', '.join(fields)}")
    return new(*(fields[name] for name in names))


@numba.njit(cache=True, nogil=True)
def observe(O, first, reward):
    """Every lane's observations ``(lanes, uavs, 7)``, action-mask rows, live agents and settled rewards
    (of ``reward``, the slot's), written into the buffers of ``O`` (:class:`ObservedArrays`).

    ``rate`` is the last slot's ``r_i(t)``, or at an episode's first slot the rate at the start cell
    (``r(t-1)`` of docs/model.md#learning). ``mask_row`` indexes the table of :class:`ObservationModel` (its last
    row: Stay only, for a UAV that flies to its region or has no task).
    """
    F, B, I, region, relay, joined, failed, local = O.F, O.B, O.I, O.region, O.relay, O.joined, O.failed, O.local
    stay_row, obs, mask_row, present, rewards = O.stay_row, O.obs, O.mask_row, O.present, O.rewards
    for i in range(obs.shape[0]):
        for u in range(obs.shape[1]):
            s = I[slotkernels.STATE, i, u]
            r = region[i, u]
            alive = B[slotkernels.ALIVE, i, u]
            obs[i, u, 0] = s
            obs[i, u, 1] = local[s, 0]
            obs[i, u, 2] = local[s, 1]
            obs[i, u, 3] = RELAY if relay[i] == u else SENSING if r >= 0 else NO_TASK
            obs[i, u, 4] = r
            obs[i, u, 5] = F[slotkernels.ENERGY, i, u]
            obs[i, u, 6] = F[slotkernels.PREV_RATE, i, u] if first else F[slotkernels.RATE, i, u]
            mask_row[i, u] = s if alive and I[slotkernels.FLIGHT, i, u] == 0 else stay_row
            # Live: alive, or waiting: for a task (a joiner before its allocation) or to join. Not failed.
            present[i, u] = not joined[i, u] or (not failed[i, u] and (alive or r < 0))
            rewards[i, u] = reward[i, u] if B[slotkernels.LEARNS, i, u] else 0.0


@numba.njit(cache=True, nogil=True)
def settle(X, begin, end):
    """The vector env's outputs of one step (or, ``begin``, of an episode's start), in one pass over ``(lanes, uavs)``:
    from what :func:`observe` wrote into ``X.observed``, shown as ``X.shown`` says, into ``X`` (:class:`StepArrays`).

    ``X.ended`` (in/out) marks the UAVs that terminated this episode (before it began: no agent). A UAV that
    was an agent before the step shows its observation; one that ended earlier shows zeros and Stay only.
    ``X.fields``/``X.mask`` are the output views (of one box array or of a dict's two).
    """
    O, M = X.observed, X.shown
    obs, present, reward, B = O.obs, O.present, O.rewards, O.B
    ended, rewards, terminations, truncations, active, learnt = (X.ended, X.rewards, X.terminations, X.truncations,
                                                                  X.active, X.learnt)
    src, dst = (obs, O.mask_row), (X.fields, X.mask)
    for i in range(obs.shape[0]):
        for u in range(obs.shape[1]):
            was = begin or not ended[i, u]
            now = was and present[i, u]
            if begin:
                ended[i, u] = not now
            elif was and not now:
                ended[i, u] = True
            terminations[i, u] = ended[i, u]
            truncations[i, u] = end and now
            active[i, u] = now
            rewards[i, u] = reward[i, u] if was and not begin else 0.0
            learnt[i, u] = was and B[slotkernels.LEARNS, i, u] and not begin
            show(M, src, dst, i, u, was)


@numba.njit(cache=True, nogil=True)
def show(M, src, dst, i, u, shown):
    """UAV ``u`` of lane ``i``'s observation, from ``src = (obs, mask_row)`` into the output views
    ``dst = (fields, mask)``: raw or normalised, or zeros (not ``shown``), as model ``M``
    (:class:`ShownArrays`) says."""
    (obs, mask_row), (fields, mask) = src, dst
    masks, low, span = M.masks, M.low, M.span
    row = mask_row[i, u] if shown else M.stay_row
    for k in range(mask.shape[2]):
        mask[i, u, k] = masks[row, k]
    if not shown:
        for k in range(fields.shape[2]):
            fields[i, u, k] = 0.0
    elif M.normalize:
        for k in range(6):
            fields[i, u, k] = (obs[i, u, k] - low[k]) / span[k]
        r = obs[i, u, 6]
        fields[i, u, 6] = r / (r + RATE_SCALE)
    else:
        for k in range(fields.shape[2]):
            fields[i, u, k] = obs[i, u, k]


@numba.njit(cache=True, nogil=True)
def show_all(M, obs, mask_row, fields, mask):
    """Every UAV's observation into the output views (:func:`show`)."""
    src, dst = (obs, mask_row), (fields, mask)
    for i in range(obs.shape[0]):
        for u in range(obs.shape[1]):
            show(M, src, dst, i, u, True)


def largest_energy(s: Scenario) -> float:
    """The most energy a UAV of scenario ``s`` can hold, J: the initial draw's top or a joiner's."""
    return float(max([s.uav.energy_max] + [float(ev.energy) for ev in s.events
                                                 if ev.kind == "uav_join" and "energy" in ev]))


class ObservationModel:
    """The bounds, spaces and transforms of one scenario's observations, in a chosen format.

    ``low``/``high`` (float32, 7) are the raw fields' bounds (``rate``'s high is ``inf``);
    :attr:`space` is one agent's Gymnasium space, :meth:`batched` turns the raw buffers of
    :func:`observe` into that format for any leading shape (lanes, UAVs).
    """

    def __init__(self, s: Scenario, observation: str = "dict", normalize: bool = False) -> None:
        if observation not in FORMATS:
            raise ValueError(f"observation must be one of {', '.join(FORMATS)}, got {observation!r}")
        self.format, self.normalize = observation, bool(normalize)
        (l1, l2), (mx, my) = s.world.grid, s.world.regions
        self.shape = shape = (l1 // mx, l2 // my)
        available, _ = action_tables(shape)
        self.states = states = shape[0] * shape[1]
        self.local = local_cells(shape)
        # Every mask an agent can have is a row of this table (the last: Stay only).
        masks = np.zeros((states + 1, MASK), dtype=np.int8)
        masks[:states] = available
        masks[states, STAY] = 1
        masks.flags.writeable = False
        self.masks = masks
        self.stay_row = states
        self.low = np.array([0, 0, 0, 0, -1, 0, 0], dtype=np.float32)
        self.high = np.array([states - 1, shape[0] - 1, shape[1] - 1, NO_TASK, mx * my - 1, largest_energy(s), np.inf],
                             dtype=np.float32)
        # The linear fields' span (a region of one cell has x, y and cell always 0: divide by 1).
        self.span = np.maximum(self.high[:6] - self.low[:6], 1.0)
        self._arrays = None
        self._space = None

    @property
    def arrays(self) -> ShownArrays:
        """This model's bundle for :func:`show` and :func:`settle` (made on first use)."""
        if self._arrays is None:
            self._arrays = _bundle(_new_shown, SHOWN, dict(masks=self.masks, stay_row=self.stay_row, low=self.low,
                                                           span=self.span, normalize=self.normalize))
        return self._arrays

    def __getstate__(self) -> dict:
        # A structref cannot be pickled, and SuperSuit and Ray copy an env by pickling it: the copy makes
        # its bundle again on first use (the arrays it points at are pickled as arrays).
        return {**self.__dict__, "_arrays": None}

    @property
    def space(self):
        """One agent's Gymnasium space (built on first use: the engine's observer needs no Gymnasium)."""
        if self._space is None:
            from gymnasium import spaces

            if self.normalize:
                low, high = np.zeros(len(FIELDS), np.float32), np.ones(len(FIELDS), np.float32)
            else:
                low, high = self.low, self.high
            if self.format == "dict":
                self._space = spaces.Dict({"observation": spaces.Box(low, high, dtype=np.float32),
                                           "action_mask": spaces.Box(0, 1, (MASK,), dtype=np.int8)})
            else:
                self._space = spaces.Box(np.concatenate([low, np.zeros(MASK, np.float32)]),
                                         np.concatenate([high, np.ones(MASK, np.float32)]), dtype=np.float32)
        return self._space

    def batched(self, obs: np.ndarray, mask_row: np.ndarray):
        """The observations of raw fields ``obs`` ``(lanes, uavs, 7)`` and mask rows ``(lanes, uavs)``, in this
        model's format: a float32 array ``(lanes, uavs, 12)`` (box) or ``{"observation": (lanes, uavs, 7),
        "action_mask": (lanes, uavs, 5)}`` (dict); new arrays."""
        out, fields, mask = self.buffers(obs.shape[:2])
        show_all(self.arrays, obs, mask_row, fields, mask)
        return out

    def buffers(self, lead: tuple):
        """Fresh output arrays for observations of leading shape ``lead``: ``(out, fields, mask)``, where
        ``out`` is what a caller is given and ``fields``/``mask`` are views of it that :func:`settle` fills."""
        if self.format == "dict":
            fields = np.empty(lead + (len(FIELDS),), np.float32)
            mask = np.empty(lead + (MASK,), np.int8)
            return {"observation": fields, "action_mask": mask}, fields, mask
        out = np.empty(lead + (len(FIELDS) + MASK,), np.float32)
        return out, out[..., :len(FIELDS)], out[..., len(FIELDS):]

    def step_outputs(self, lead: tuple, ended: np.ndarray):
        """``(out, arrays)``: output buffers of leading shape ``lead`` for :func:`settle` (``out`` as
        :meth:`buffers` gives it, ``arrays`` the arrays of :data:`STEP` by name, with ``ended`` the caller's
        own). Python reads these arrays, not the bundle (a structref has no Python attributes)."""
        out, fields, mask = self.buffers(lead)
        arrays = dict(ended=ended, fields=fields, mask=mask, rewards=np.empty(lead, np.float32),
                      **{name: np.empty(lead, np.bool_)
                         for name in ("terminations", "truncations", "active", "learnt")})
        return out, arrays

    @staticmethod
    def fresh(out):
        """A copy of an output of :meth:`buffers` (a box array or a dict of two)."""
        return {k: v.copy() for k, v in out.items()} if isinstance(out, dict) else out.copy()

    def zeros(self):
        """One agent's observation of a UAV that is gone (SuperSuit's black death: zeros, Stay only in the mask)."""
        fields = np.zeros(len(FIELDS), np.float32)
        mask = self.masks[self.stay_row]
        if self.format == "dict":
            return {"observation": fields, "action_mask": mask}
        return np.concatenate([fields, mask.astype(np.float32)])


def step_arrays(observed: ObservedArrays, shown: ShownArrays, arrays: dict) -> StepArrays:
    """The :class:`StepArrays` of a reader's bundle, a model's and the outputs of
    :meth:`ObservationModel.step_outputs`."""
    return _bundle(_new_step, STEP, dict(arrays, observed=observed, shown=shown))


class Reader:
    """An observer's buffers ``(lanes, uavs)`` and the compiled reading of a batch's arrays into them (:func:`observe`).

    ``obs``, ``mask_row``, ``present`` and ``rewards`` are written in place at every :meth:`read`; the
    bundle is made again only when the batch changes.
    """

    def __init__(self, model: ObservationModel, lanes: int, uavs: int) -> None:
        self.local, self.stay_row = model.local, model.stay_row
        self.obs = np.zeros((lanes, uavs, len(FIELDS)), dtype=np.float32)
        self.mask_row = np.zeros((lanes, uavs), dtype=np.int64)
        self.present = np.zeros((lanes, uavs), dtype=np.bool_)
        self.rewards = np.zeros((lanes, uavs))
        self.batch = None
        self.arrays = None

    def __getstate__(self) -> dict:
        # Pickled without its bundle (see ObservationModel.__getstate__): the copy binds again at its first read.
        return {**self.__dict__, "arrays": None, "batch": None}

    def bind(self, batch) -> None:
        s, c, f = batch.slots, batch.centre, batch.fleet
        self.arrays = _bundle(_new_observed, OBSERVED, dict(
            F=s.F, B=s.B, I=s.I, region=c.region, relay=c.relay, joined=f.joined, failed=f.failed, local=self.local,
            stay_row=self.stay_row, obs=self.obs, mask_row=self.mask_row, present=self.present, rewards=self.rewards))
        self.batch = batch

    def read(self, batch, first: bool, reward: np.ndarray) -> None:
        """Every UAV's observation of ``batch`` now, with ``reward`` the slot's rewards (``first``: an
        episode's first slot)."""
        if batch is not self.batch:
            self.bind(batch)
        observe(self.arrays, first, reward)


class BatchObserver:
    """What :mod:`uavsim.env` observes, for every UAV of every lane of a batch (``MobilitySpec.observer``).

    A mobility strategy calls :meth:`observe` in ``act(t, ...)`` with ``first = t == 0``: the same
    compiled reading of the batch's arrays as the env's, at the same point of the slot.
    """

    def __init__(self, batch) -> None:
        self._b = batch
        self._models: dict = {}
        lanes, uavs = batch.lanes, batch.uavs
        self._reader = Reader(self.model(), lanes, uavs)  # local cells and Stay's row: the same in every format
        self.obs, self.mask_row = self._reader.obs, self._reader.mask_row
        self._zero = np.zeros((lanes, uavs))

    def model(self, observation: str = "dict", normalize: bool = False) -> ObservationModel:
        key = (observation, bool(normalize))
        if key not in self._models:
            self._models[key] = ObservationModel(self._b.scenario, observation, normalize)
        return self._models[key]

    def observe(self, first: bool, observation: str = "dict", normalize: bool = False):
        """Every UAV's observation now, ``(lanes, uavs, ...)`` in the format asked (new arrays)."""
        self._reader.read(self._b, bool(first), self._zero)
        return self.model(observation, normalize).batched(self.obs, self.mask_row)


def mask_of(obs) -> np.ndarray:
    """The action mask ``(..., 5)`` (bool) of observations in either format."""
    if isinstance(obs, dict):
        return np.asarray(obs["action_mask"]).astype(bool)
    return np.asarray(obs)[..., len(FIELDS):] > 0.5
