"""What an agent observes of the engine's arrays: one builder for the env, the vector env and policy strategies.

Per UAV, seven fields (:data:`FIELDS`) and an action mask of five. The fields
are read from the batch's stacks by one compiled call (:func:`observe`), for
every lane at once. Two options shape what a learner gets:

* ``normalize``: every field mapped into [0, 1] with finite bounds
  (:meth:`ObservationModel.normalise`): ``cell``, ``x``, ``y``, ``role``,
  ``region`` and ``energy`` linearly between their bounds (``region`` -1, no
  region, is 0); ``rate`` squashed as ``r / (r + RATE_SCALE)``, which keeps
  its order and needs no bound the physics does not give (a faded rate has none);
* ``observation="box"``: the fields and the mask in one float32 ``Box`` of 12
  (the mask's five 0/1 entries last), for libraries that take one array
  (SuperSuit's black death, Stable-Baselines3's ``MlpPolicy``); ``"dict"``
  keeps ``{"observation", "action_mask"}`` (TorchRL, RLlib).
"""

from __future__ import annotations

import numba
import numpy as np

from uavsim import slotkernels
from uavsim.physics.topology import STAY, action_tables, local_cells

#: The entries of an agent's ``observation`` vector, in order.
FIELDS = ("cell", "x", "y", "role", "region", "energy", "rate")
#: ``role``'s values.
SENSING, RELAY, NO_TASK = 0, 1, 2
#: The rate, bit/s/Hz, that a normalised observation shows as 0.5 (``r / (r + RATE_SCALE)``): about a
#: sensing UAV's rate on the default scenario (10,000 bit/s/Hz per 600-slot episode over 4 UAVs).
RATE_SCALE = 4.0
#: The observation formats.
FORMATS = ("dict", "box")
MASK = 5


@numba.njit(cache=True, nogil=True)
def observe(F, B, I, region, relay, joined, failed, local, first, reward, learns, stay_row, obs, mask_row, present,
            rewards):
    """Every lane's observations ``(lanes, uavs, 7)``, action-mask rows, live agents and settled rewards,
    written into the buffers.

    ``rate`` is the last slot's ``r_i(t)``, or at an episode's first slot the rate at the start cell
    (``r(t-1)`` of SPEC 5). ``mask_row`` indexes the table of :class:`ObservationModel` (its last
    row: Stay only, for a UAV that flies to its region or has no task).
    """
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
            rewards[i, u] = reward[i, u] if learns[i, u] else 0.0


def largest_energy(s: dict) -> float:
    """The most energy a UAV of scenario ``s`` can hold, J: the initial draw's top or a joiner's."""
    return float(max([s["uav"]["energy_max"]] + [float(ev["energy"]) for ev in s["events"]
                                                 if ev["kind"] == "uav_join" and "energy" in ev]))


class ObservationModel:
    """The bounds, spaces and transforms of one scenario's observations, in a chosen format.

    ``low``/``high`` (float32, 7) are the raw fields' bounds (``rate``'s high is ``inf``);
    :attr:`space` is one agent's Gymnasium space, :meth:`batched` turns the raw buffers of
    :func:`observe` into that format for any leading shape (lanes, UAVs).
    """

    def __init__(self, s: dict, observation: str = "dict", normalize: bool = False) -> None:
        from gymnasium import spaces

        if observation not in FORMATS:
            raise ValueError(f"observation must be one of {', '.join(FORMATS)}, got {observation!r}")
        self.format, self.normalize = observation, bool(normalize)
        (l1, l2), (mx, my) = s["world"]["grid"], s["world"]["regions"]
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
        self._span = np.maximum(self.high[:6] - self.low[:6], 1.0)
        if self.normalize:
            low, high = np.zeros(len(FIELDS), np.float32), np.ones(len(FIELDS), np.float32)
        else:
            low, high = self.low, self.high
        fields = spaces.Box(low, high, dtype=np.float32)
        mask = spaces.Box(0, 1, (MASK,), dtype=np.int8)
        if observation == "dict":
            self.space = spaces.Dict({"observation": fields, "action_mask": mask})
        else:
            self.space = spaces.Box(np.concatenate([low, np.zeros(MASK, np.float32)]),
                                    np.concatenate([high, np.ones(MASK, np.float32)]), dtype=np.float32)
        self.fields_space = fields

    def normalise(self, obs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Raw fields ``(..., 7)`` into [0, 1] (see the module doc)."""
        out = np.empty_like(obs) if out is None else out
        np.subtract(obs[..., :6], self.low[:6], out=out[..., :6])
        np.divide(out[..., :6], self._span, out=out[..., :6])
        r = obs[..., 6]
        np.divide(r, r + np.float32(RATE_SCALE), out=out[..., 6])
        return out

    def batched(self, obs: np.ndarray, mask_row: np.ndarray):
        """The observations of raw fields ``obs`` ``(..., 7)`` and mask rows ``(...)``, in this model's format:
        a float32 array ``(..., 12)`` (box) or ``{"observation": (..., 7), "action_mask": (..., 5)}`` (dict); new arrays."""
        fields = self.normalise(obs) if self.normalize else obs.copy()
        mask = self.masks[mask_row]
        if self.format == "dict":
            return {"observation": fields, "action_mask": mask}
        return np.concatenate([fields, mask.astype(np.float32)], axis=-1)

    def zeros(self):
        """One agent's observation of a UAV that is gone (SuperSuit's black death: zeros, Stay only in the mask)."""
        fields = np.zeros(len(FIELDS), np.float32)
        mask = self.masks[self.stay_row]
        if self.format == "dict":
            return {"observation": fields, "action_mask": mask}
        return np.concatenate([fields, mask.astype(np.float32)])


def mask_of(obs) -> np.ndarray:
    """The action mask ``(..., 5)`` (bool) of observations in either format."""
    if isinstance(obs, dict):
        return np.asarray(obs["action_mask"]).astype(bool)
    return np.asarray(obs)[..., len(FIELDS):] > 0.5
