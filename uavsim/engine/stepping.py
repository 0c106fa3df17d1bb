"""One run driven slot by slot from outside: the stepping API of the engine, with no threads.

The run is a one-lane :class:`uavsim.engine.batch.Batch` on its own SimPy
environment, simulated by the very processes of ``uavsim run`` (:func:`uavsim.engine.batch.mission`,
``episode``, ``slot``, ``battery`` and the dynamic processes of :mod:`uavsim.engine.events`), with
the same kernels and metrics. Only the mobility strategy is replaced, by a :class:`Driver`:

* where the engine asks the mobility agent for the next actions (an episode's
  first slot, and the end of every slot but the last), the process first
  yields ``driver.wait(t)``, an event that nobody has triggered yet;
* :meth:`Driver.resume` triggers it and steps the SimPy environment, event by
  event, until the process waits again (or the mission ends): the caller gets
  control back exactly at the point where actions are needed, and nothing
  after that point has happened yet;
* the agent's ``act`` then returns the actions given from outside, and the
  slot goes on as in ``uavsim run``.

At the end of each episode (after its record) the process also waits, so that
the caller sees the episode's last state before the next episode resets it.
"""

from __future__ import annotations

import numba
import numpy as np

from uavsim.engine.batch import Batch, battery, build_world, mission
from uavsim.physics.topology import STAY
from uavsim.scenario.schema import Scenario


@numba.njit(cache=True, nogil=True)
def stay_outside(available, state, given, out):
    """``out = given`` where the action stays inside the region, Stay elsewhere (an action outside 0..4 too)."""
    lanes, uavs = state.shape
    for i in range(lanes):
        for u in range(uavs):
            a = given[i, u]
            out[i, u] = a if 0 <= a <= STAY and available[state[i, u], a] else STAY
    return out


class Driver:
    """The mobility agent of a batch whose actions come from outside (see the module doc).

    ``t`` is the slot whose actions the run waits for, or None when it waits at an episode's end.
    ``given`` (int64 ``(lanes, uavs)``) holds the caller's actions; ``reward`` the last slot's rewards
    as the reward strategy gave them (which UAVs learn from them is the slots' ``learns`` row).

    ``follow``: ``(factory, columns)``, the scenario's mobility strategy (its factory, as the engine would
    call it) and the UAV columns moved from outside; every other UAV follows that strategy, which sees
    every call it sees in ``uavsim run`` (it learns from the outside moves too, as its protocol says).
    """

    def __init__(self, follow=None) -> None:
        self.follow = follow
        self.inner = None
        self.env = None
        self.go = None  # the event the run waits on
        self.waiting = False
        self.t: int | None = None
        self.reward = None

    # -- the mobility agent (uavsim.plugin.protocol.Mobility), as the engine calls it --
    def mobility(self, spec):
        """The agent for ``spec`` (the engine's call in place of the mobility strategy's factory)."""
        self.spec = spec
        self.given = np.full((spec.lanes, spec.uavs), STAY, dtype=np.int64)
        self.actions = np.full((spec.lanes, spec.uavs), STAY, dtype=np.int64)
        self.reward = np.zeros((spec.lanes, spec.uavs))
        if self.follow is not None:
            factory, columns = self.follow
            self.inner, self.columns = factory(spec), list(columns)
        return self

    def allocate(self, region) -> None:
        if self.inner is not None:
            self.inner.allocate(region)
        # (the caller reads the regions from the batch, its BatchView, when it needs them)

    def begin_episode(self, episode, streams, steps) -> None:
        if self.inner is not None:
            self.inner.begin_episode(episode, streams, steps)
        # (the caller draws whatever it needs itself)

    def act(self, t, state, alive):
        out = stay_outside(self.spec.available, state, self.given, self.actions)
        if self.inner is None:
            return out
        theirs = np.array(self.inner.act(t, state, alive), dtype=np.int64)
        theirs[:, self.columns] = out[:, self.columns]
        return theirs

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        self.reward = reward  # (the last slot's: there is no wait after it)
        if self.inner is not None:
            self.inner.learn(t, state, action, reward, next_state, mask)

    # -- the hand-over with the caller --
    def wait(self, t: int | None, reward=None):
        """Called by the engine's processes: the event to yield until the caller gives slot ``t``'s actions
        (``reward``: the slot just ended's)."""
        if reward is not None:
            self.reward = reward
        self.t, self.waiting = t, True
        self.go = self.env.event()
        return self.go

    def resume(self, until) -> None:
        """Let the waiting process go on; step the SimPy environment until it waits again or ``until`` triggers."""
        env = self.env
        if self.go is not None:
            self.waiting = False
            self.go.succeed()
            self.go = None
        while not self.waiting and not until.triggered:
            env.step()


class SteppedRun:
    """Run ``run`` of scenario ``s`` (or the runs of a list, one lane each) as a batch whose moves come from outside.

    After construction the run waits for the actions of episode 0's first slot.
    ``advance()`` goes on with the waited-for slot's actions, written into ``driver.given``
    (int ``(lanes, uavs)``), or after an episode's end; ``finished`` tells when the run's last episode is over.
    The lanes go through the same slots together (one SimPy slot for all, as in ``uavsim run``). The
    episodes' records go to ``sink`` (a :class:`uavsim.io.results.Results`) as in ``uavsim run``.
    """

    def __init__(self, s: Scenario, chosen, run, hook, sink, label: str = "", first_allocations=None,
                 outside=None) -> None:
        runs = [int(run)] if np.ndim(run) == 0 else [int(r) for r in run]
        # ``outside``: the UAV columns moved from outside (None: all); the others follow the scenario's strategy.
        self.driver = Driver(None if outside is None else (chosen.mobility, outside))
        self.batch = b = Batch(s, build_world(s), chosen, runs, hook, sink, label=label, driver=self.driver,
                               first_allocations={} if first_allocations is None else first_allocations)
        self.driver.env = env = b.env
        env.process(battery(env, b))
        self.mission = env.process(mission(env, b))
        self.driver.resume(self.mission)

    @property
    def finished(self) -> bool:
        return self.mission.triggered

    @property
    def t(self) -> int | None:
        return self.driver.t

    def advance(self) -> None:
        """Go on with the actions in ``driver.given`` (ignored at an episode's end)."""
        self.driver.resume(self.mission)
        if self.mission.triggered and not self.mission.ok:
            raise self.mission.value
