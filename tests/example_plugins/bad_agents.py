"""Mobility agents that break the protocol, each in one way: the engine must stop with one line naming it."""

import numba
import numpy as np

from uavsim import STAY, Kernel, Strategy, hookimpl


class NoLearn:
    """Everything but ``learn``."""

    def __init__(self, spec) -> None:
        self.spec = spec

    def allocate(self, region) -> None:
        pass

    def begin_episode(self, episode, streams, steps) -> None:
        pass

    def act(self, t, state, alive):
        return np.full((self.spec.lanes, self.spec.uavs), STAY, dtype=np.int64)


class Stay(NoLearn):
    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass


class FloatActions(Stay):
    def act(self, t, state, alive):
        return np.full((self.spec.lanes, self.spec.uavs), 4.0)


class WrongShape(Stay):
    def act(self, t, state, alive):
        return np.full(self.spec.uavs, STAY, dtype=np.int64)


class Seven(Stay):
    def act(self, t, state, alive):
        return np.full((self.spec.lanes, self.spec.uavs), 7, dtype=np.int64)


@numba.njit(cache=True)
def float_kernel(out, t, state, action, reward, next_state, mask, alive):
    return out * 1.0


class FloatKernel(Stay):
    def kernel(self):
        return Kernel(float_kernel, (np.zeros((self.spec.lanes, self.spec.uavs)),))


class PartialKernel(Stay):
    def kernel(self):
        from functools import partial
        return partial(float_kernel, 0)


AGENTS = {"float-actions": FloatActions, "wrong-shape": WrongShape, "seven": Seven, "no-learn": NoLearn,
          "float-kernel": FloatKernel, "partial-kernel": PartialKernel}


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", name, lambda params, cls=cls: cls, "a broken agent") for name, cls in AGENTS.items()]
