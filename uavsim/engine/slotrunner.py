"""The slot kernels bound to a batch's arrays, and the boundary the strategies' outputs cross
(docs/model.md#time).

One concern of the engine's batch (:mod:`uavsim.engine.batch`): the SimPy ``slot``
process says *when* each phase happens; a :class:`SlotRunner` says *how*, with
the compiled kernels of :mod:`uavsim.engine.slotkernels` bound once to the batch's
:class:`uavsim.engine.slotkernels.SlotArrays` (the arrays of
:class:`uavsim.engine.lanestate.SlotState` with the tables and costs; they change in place), and with every
value a strategy returns checked before a kernel reads it: a wrong dtype,
shape or action is a one-line :class:`StrategyError` naming the strategy,
never a numba traceback.

The mobility agent and the reward may declare compiled kernels
(:mod:`uavsim.engine.fusion`); when both do, the slot's end runs as one compiled call.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from uavsim.engine import fusion, slotkernels
from uavsim.engine.emergency_centre import StrategyError
from uavsim.engine.lanestate import SlotState
from uavsim.plugin.errors import PASS, failed
from uavsim.plugin.protocol import MOBILITY_METHODS, Kernel
from uavsim.physics.topology import STAY


class SlotRunner:
    """A batch's slot phases: the kernels with their fixed arguments, and the strategies' checked outputs."""

    def __init__(self, slots: SlotState, arrays: slotkernels.SlotArrays, names: dict, agent, reward,
                 trace: bool, plugins: dict | None = None) -> None:
        self.slots = slots  # the rows by name
        self.arrays = arrays  # the same arrays, with the tables and costs: every kernel's first argument
        self.names = names  # the strategy in force at every extension point, for the messages
        self.plugins = plugins or {}  # the plugin offering each, for the messages
        self.agent, self.trace = agent, trace
        self.shape = slots.state.shape
        self.check_agent()
        # A reward with memory through an episode gives a fresh reward at each episode's start (uavsim.plugin.protocol).
        self.episode_reward = getattr(reward, "begin_episode", None)
        if self.episode_reward is not None and not callable(self.episode_reward):
            raise self.error("reward", "the reward's 'begin_episode' is not a method")
        self.set_reward(reward if self.episode_reward is None else self.episode_reward(*self.shape))
        self.learn_act = self._learn_then_act
        self.checked_kernel = None  # the mobility kernel and arguments checked last (begin_episode)
        self.fused = None  # the fused slot end, set at each episode's start
        self.bound = None  # (reward_args, mobility_args, their FusedArgs) of the last fused episode
        self.sensing_phase = partial(slotkernels.sensing_phase, arrays)
        self.end_slot = partial(slotkernels.end_slot, arrays)
        self.reward_inputs = slotkernels.reward_inputs.py_func
        self.mobility_inputs = slotkernels.mobility_inputs.py_func

    def set_reward(self, reward) -> None:
        """The reward in force: a function ``(rate, previous, moved)``, or a Kernel (its compiled fast path)."""
        if not callable(reward):
            raise self.error("reward", f"the {'factory' if self.episode_reward is None else 'begin_episode()'} "
                             f"returned a {type(reward).__name__}; expected a function (rate, previous, moved) "
                             "or a uavsim.Kernel")
        self.reward = reward
        # A reward declares its compiled kernel by being a Kernel; any other function runs unfused.
        self.reward_kernel = self.declared("reward", lambda: reward if isinstance(reward, Kernel) else None)

    def _learn_then_act(self, t, state, action, reward, next_state, mask, alive):
        self.agent.learn(t, state, action, reward, next_state, mask)
        return self.agent.act(t + 1, next_state, alive)

    # -- the strategies' boundary -------------------------------------------
    def error(self, point: str, what: str) -> StrategyError:
        plugin = f"plugin {self.plugins[point]!r}: " if point in self.plugins else ""
        return StrategyError(f"{plugin}{point} strategy {self.names[point]!r}: {what}")

    def call(self, point: str, call: str, fn, *args):
        """``fn(*args)``, code of the strategy at ``point``: what it raises is one line naming the strategy (and its
        plugin), never an "internal error". (A try costs nothing until something is raised.)"""
        try:
            return fn(*args)
        except PASS:
            raise
        except Exception as exc:
            raise self.error(point, failed(call, exc)) from None

    def check_agent(self) -> None:
        """Refuse a mobility agent without the methods of :class:`uavsim.plugin.protocol.Mobility`."""
        missing = [m for m in MOBILITY_METHODS if not callable(getattr(self.agent, m, None))]
        if missing:
            raise self.error("mobility", f"the agent ({type(self.agent).__name__}) has no method "
                             f"{', '.join(missing)}; a mobility agent needs {', '.join(MOBILITY_METHODS)}")
        if getattr(self.agent, "kernel", None) is not None and not callable(self.agent.kernel):
            raise self.error("mobility", "the agent's 'kernel' is not a method")

    def declared(self, point: str, get):
        """The ``(kernel, fixed_args)`` a strategy declares (see :mod:`uavsim.engine.fusion`), checked, or None."""
        try:
            return fusion.compiled(get())
        except fusion.KernelError as exc:
            raise self.error(point, str(exc)) from None

    def checked(self, point: str, what: str, value, dtype):
        """``value`` if it is a ``(lanes, uavs)`` array of ``dtype``; else a one-line :class:`StrategyError`."""
        if type(value) is np.ndarray and value.dtype == dtype and value.shape == self.shape:
            return value
        got = (f"an array of {value.dtype}, shape {value.shape}" if isinstance(value, np.ndarray)
               else f"a {type(value).__name__}")
        raise self.error(point, f"{what} returned {got}; expected {np.dtype(dtype).name} "
                         f"of shape (lanes, uavs) = {self.shape}")

    def check_actions(self, bad: int, action=None) -> None:
        """Refuse a mobility strategy that leaves the region or the actions 0..4 (``bad`` live UAVs did)."""
        if bad:
            action = self.slots.action if action is None else action
            outside = action[self.slots.alive & ((action < 0) | (action > STAY))]
            raise self.error("mobility", f"chose action {int(outside[0])}, outside 0..4 (UP, DOWN, LEFT, "
                             "RIGHT, STAY)" if outside.size else "chose an action that leaves the region")

    def begin_episode(self) -> None:
        """At an episode's start: the agent's declared kernel (checked), and the fused slot end if both declare one."""
        if self.episode_reward is not None:
            self.set_reward(self.episode_reward(*self.shape))
            self.checked_kernel = None  # new reward arguments: check the kernels again (a few microseconds)
        kernel = getattr(self.agent, "kernel", None)
        mobility = self.declared("mobility", lambda: None if kernel is None else kernel())
        self.learn_act = Kernel(mobility[0], mobility[1]) if mobility else self._learn_then_act
        self.fused = None
        if mobility is None or self.reward_kernel is None:
            return
        if not self.same_as_checked(mobility):
            self.check_kernels(mobility)
        fused = None if self.trace else fusion.fuse(self.reward_kernel, mobility)
        if fused is not None:
            kernel, reward_args, mobility_args = fused
            self.fused = fusion.bound(kernel, self.bind(reward_args, mobility_args))

    def bind(self, reward_args: tuple, mobility_args: tuple) -> fusion.FusedArgs:
        """The fused slot end's bundle: the last one while the strategies bind the very same objects (typing a
        strategy's own bundle inside a tuple costs numba tens of microseconds: once, not every episode)."""
        last = self.bound
        if (last is None or len(last[0]) != len(reward_args) or len(last[1]) != len(mobility_args)
                or not all(x is y for x, y in zip(last[0] + last[1], reward_args + mobility_args))):
            self.bound = (reward_args, mobility_args, fusion.fused_args(self.arrays, reward_args, mobility_args))
        return self.bound[2]

    def same_as_checked(self, mobility) -> bool:
        """Whether the agent binds what was checked last episode: the same arrays, scalars of the same types.

        (Most agents bind the same arrays every episode; numba's typing costs several microseconds an
        argument, a tenth of a short episode.) The checked arrays stay referenced, so their ids stay theirs.
        """
        last = self.checked_kernel
        if last is None or last[0] is not mobility[0] or len(last[1]) != len(mobility[1]):
            return False
        # A bundle (a numba structref) is the same when numba's type of it is: the same fields of the same types.
        return all(x is y if type(x) is np.ndarray else type(x) is type(y) and getattr(x, "_numba_type_", None) ==
                   getattr(y, "_numba_type_", None) for x, y in zip(last[1], mobility[1]))

    def check_kernels(self, mobility) -> None:
        """The kernels' results, typed by numba for the engine's arrays: a wrong dtype never reaches the slots."""
        s = self.slots
        try:
            fusion.returns_array(self.reward_kernel[0], self.reward_kernel[1] + self.reward_inputs(self.slots),
                                 np.float64, "rewards")
        except fusion.KernelError as exc:
            raise self.error("reward", str(exc)) from None
        try:
            fusion.returns_array(mobility[0], mobility[1] + self.mobility_inputs(self.slots, 0, s.action, s.rate),
                                 np.int64, "actions")
        except fusion.KernelError as exc:
            raise self.error("mobility", str(exc)) from None
        self.checked_kernel = mobility

    # -- the phases ---------------------------------------------------------
    def first_actions(self) -> np.ndarray:
        """The agent's actions for an episode's first slot, checked (and kept in the ``action`` row, which
        the fused slot end reads and then keeps up to date)."""
        s = self.slots
        action = self.checked("mobility", "act()", self.call("mobility", "act()", self.agent.act, 0, s.state, s.alive),
                              np.int64)
        s.action[:] = action
        return action

    def start(self, action: np.ndarray) -> int:
        """A slot's start: the moves, then whether each relay serves. Returns the number of deaths."""
        bad, deaths = slotkernels.start_slot(self.arrays, action)
        self.check_actions(bad, action)
        return deaths

    def rewards(self) -> np.ndarray:
        """The reward strategy's rewards for the slot just sent, checked."""
        reward = self.call("reward", "the reward", self.reward, *self.reward_inputs(self.slots))
        return self.checked("reward", "the reward", reward, np.float64)

    def next_actions(self, t: int, action: np.ndarray, reward: np.ndarray) -> np.ndarray:
        """The agent learns from slot ``t`` and chooses the next slot's actions, checked."""
        action = self.call("mobility", "learn() then act()", self.learn_act,
                           *self.mobility_inputs(self.slots, t, action, reward))
        return self.checked("mobility", "act()", action, np.int64)

    def settle(self, reward: np.ndarray) -> None:
        """Rewards of UAVs that did not learn to 0, the episode's sums, ``r(t-1) <- r(t)``."""
        slotkernels.add_reward(self.arrays, reward)

    def end(self, reward: np.ndarray, action: np.ndarray) -> int:
        """The slot's end: settle ``reward``, then start the next slot with ``action``. Returns the deaths."""
        if self.trace:  # the observers saw the rewards settled already
            return self.start(action)
        bad, deaths = self.end_slot(reward, action)
        self.check_actions(bad, action)
        return deaths

    def relay_serves(self) -> None:
        """Whether each lane's relay serves now (after a failure or a re-allocation changed it)."""
        slotkernels.relay_phase(self.arrays)

    def last_learning(self, t: int, action: np.ndarray, reward: np.ndarray) -> None:
        """The episode's last slot: settle the rewards, the agent learns, no next move."""
        if not self.trace:
            self.settle(reward)
        self.call("mobility", "learn()", self.agent.learn,
                  *self.mobility_inputs(self.slots, t, action, reward)[:-1])  # learn(): all but alive

    def fused_end(self, t: int) -> int:
        """Sensing, rewards, learning and the next moves in one compiled call. Returns the deaths."""
        died, bad = self.fused(t)
        self.check_actions(bad)
        return died
