"""A third-party mobility strategy in one file, using only uavsim's public names.

``patrol``: every UAV flies straight on in its heading while it can and turns
clockwise (UP -> RIGHT -> DOWN -> LEFT) at the region's edge; every
``stay_every``-th slot it hovers (STAY) instead (0: never). It learns nothing.

The agent has the four methods every mobility agent needs (``allocate``,
``begin_episode``, ``act``, ``learn``), and declares its compiled kernel through
``kernel()``: the engine then runs it fused with the slot (the fast path).
``patrol-numpy`` is the same agent without ``kernel()``: plain numpy on the
slower unfused path, with the same results.
"""

import numba
import numpy as np

from uavsim import DOWN, LEFT, RIGHT, STAY, UP, Kernel, MobilitySpec, Strategy, hookimpl

CLOCKWISE = np.array([RIGHT, LEFT, UP, DOWN, STAY])  # the next heading after UP, DOWN, LEFT, RIGHT


@numba.njit(cache=True)
def patrol_kernel(available, heading, clockwise, stay_every, out, t, state, action, reward, next_state, mask, alive):
    """learn (nothing) from slot ``t``, then act for slot ``t + 1``."""
    for i in range(state.shape[0]):
        for n in range(state.shape[1]):
            s = next_state[i, n]
            for _ in range(4):
                if available[s, heading[i, n]]:
                    break
                heading[i, n] = clockwise[heading[i, n]]
            hover = stay_every > 0 and (t + 1) % stay_every == 0
            out[i, n] = STAY if hover or not available[s, heading[i, n]] else heading[i, n]
    return out


class Patrol:
    def __init__(self, spec: MobilitySpec, stay_every: int) -> None:
        self.spec, self.stay_every = spec, int(stay_every)
        self.heading = np.full((spec.lanes, spec.uavs), UP, dtype=np.int64)
        self.actions = np.zeros((spec.lanes, spec.uavs), dtype=np.int64)

    def allocate(self, region) -> None:
        self.heading[:] = UP

    def begin_episode(self, episode, streams, steps) -> None:
        self.heading[:] = UP

    def act(self, t, state, alive):
        """The same rule as the kernel, in numpy."""
        for _ in range(4):
            blocked = ~self.spec.available[state, self.heading]
            self.heading[blocked] = CLOCKWISE[self.heading[blocked]]
        hover = self.stay_every > 0 and t % self.stay_every == 0
        ok = self.spec.available[state, self.heading]
        self.actions[:] = np.where(ok & (not hover), self.heading, STAY)
        return self.actions

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass

    def kernel(self) -> Kernel:
        return Kernel(patrol_kernel, (self.spec.available, self.heading, CLOCKWISE, self.stay_every, self.actions))


class PatrolNumpy(Patrol):
    kernel = None  # no compiled kernel: the plain numpy path


@hookimpl
def uavsim_strategies():
    return [
        Strategy("mobility", "patrol", lambda params: lambda spec: Patrol(spec, params["stay_every"]),
                 "fly straight on, turn clockwise at the edge, hover every stay_every-th slot"),
        Strategy("mobility", "patrol-numpy", lambda params: lambda spec: PatrolNumpy(spec, params["stay_every"]),
                 "patrol in plain numpy (unfused)"),
    ]


@hookimpl
def uavsim_addparameters(parameters):
    for owner in ("patrol", "patrol-numpy"):
        parameters.add(owner, "stay_every", "int", 0, "hover every this many slots (0: never)", low=0, high=10**6)
