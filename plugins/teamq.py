"""Team Q-learning: one centralised learner for the whole fleet of a lane (the authors' earlier scheme).

The learner's state is the joint cell of all ``N`` UAVs, its action the joint
move, its reward the sum of the UAVs' rewards (eq:reward summed over the UAVs
that learn in the slot). Updates and exploration are those of ``q-learning``
(eq:Qupdate, eq:epsgreedy) with the same ``alpha``, ``gamma`` and
``epsilon``; a joint move is available when every UAV's move stays in its
region, and ties between equal Q-values break uniformly at random.

With ``S = R1 * R2`` cells per region the table has

    states  = S ** N        (joint state: UAV n's cell is digit n in base S)
    actions = 5 ** N        (joint move: UAV n's action is digit n in base 5)

entries ``states x actions`` per lane (float64), against ``N * S * 5`` for N
independent learners. A setting whose table (one lane's) would pass
``plugin.team-q-learning.max_table_mb`` (default 1024 MiB) is refused before
anything runs. The table is allocated zeroed; the operating system backs only
the pages that learning touches, but the cap is on the full table.

UAVs of every column take part in the joint state, those without a task or
dead included (their cell then stays fixed and their part of the move has no
effect). The table is kept across re-allocations: its states are cells
inside the regions, whatever the regions are.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from uavsim import Kernel, ScenarioError, Strategy, hookimpl, uav_columns
from uavsim.scenario.schema import Scenario

NAME = "team-q-learning"
DEFAULTS = {"max_table_mb": 1024}
ACTIONS = 5

jit = numba.njit(cache=True, nogil=True)


@structref.register
class TeamTablesType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class TeamTables(structref.StructRefProxy):
    """The learner's tables, episode draws and constants: the kernels' one fixed argument (a numba structref,
    as q-learning's ``QTables``), made by :func:`team_tables` by name."""


#: The bundle's fields, in the order numba stores them: name -> what it holds.
FIELDS = {
    "q": "float (lanes, joint states, joint moves): the Q-tables",
    "available": "bool (cells, 5): which actions stay inside the region",
    "cells": "cells per region, the base of a joint state (int)",
    "u": "float (lanes, steps, 1): the episode's uniforms, one per lane per slot",
    "epsilon": "exploration probability (float)",
    "out": "int64 (lanes, uavs): the actions buffer the kernels write and return",
    "alpha": "learning rate (float)",
    "gamma": "discount factor (float)",
}
structref.define_proxy(TeamTables, TeamTablesType, list(FIELDS))


@jit
def _new_team_tables(*fields):
    return TeamTables(*fields)


def team_tables(**fields) -> TeamTables:
    """The bundle of :data:`FIELDS`, given by name (the arrays themselves, never copies)."""
    if set(fields) != set(FIELDS):
        raise TypeError(f"team_tables() needs exactly {', '.join(FIELDS)}; got {', '.join(fields)}")
    return _new_team_tables(*(fields[name] for name in FIELDS))


def table_size(cells: int, uavs: int) -> tuple[int, int, int]:
    """``(states, joint actions, bytes)`` of one lane's table: ``S**N``, ``5**N``, ``8 * S**N * 5**N``."""
    states, actions = cells ** uavs, ACTIONS ** uavs
    return states, actions, 8 * states * actions


@jit
def encode(digits, base):
    """Digit n (UAV n's cell, or its action) is worth ``base ** n``: a joint state or a joint move."""
    code = 0
    scale = 1
    for n in range(digits.shape[0]):
        code += digits[n] * scale
        scale *= base
    return code


@jit
def joint_moves(available, cells, s, uavs, codes):
    """Write the joint moves available in joint state ``s`` into ``codes``; return how many there are.

    A joint move is available when every UAV's action is; they are listed as an
    odometer over each UAV's available actions, UAV 0's digit turning fastest.
    """
    moves = np.empty((uavs, ACTIONS), dtype=np.int64)
    counts = np.empty(uavs, dtype=np.int64)
    rest = s
    for n in range(uavs):
        cell = rest % cells
        rest //= cells
        c = 0
        for a in range(ACTIONS):
            if available[cell, a]:
                moves[n, c] = a
                c += 1
        counts[n] = c
    digit = np.zeros(uavs, dtype=np.int64)
    total = 0
    while True:
        code = 0
        scale = 1
        for n in range(uavs):
            code += moves[n, digit[n]] * scale
            scale *= ACTIONS
        codes[total] = code
        total += 1
        n = 0
        while n < uavs:  # the next odometer position
            digit[n] += 1
            if digit[n] < counts[n]:
                break
            digit[n] = 0
            n += 1
        if n == uavs:
            return total


@jit
def best_joint(q, i, s, codes, count):
    """``(max, ties, first)`` of ``Q(s, .)`` of lane ``i`` over the joint moves ``codes[:count]``."""
    best = -np.inf
    ties = 0
    first = -1
    for k in range(count):
        v = q[i, s, codes[k]]
        if v > best:
            best = v
            ties = 1
            first = codes[k]
        elif v == best:
            ties += 1
    return best, ties, first


@jit
def choose(T, i, s, x, codes):
    """eq:epsgreedy for lane ``i`` in joint state ``s`` from one uniform ``x`` (see q-learning's epsilon_greedy),
    into ``T.out``."""
    q, available, cells, epsilon, out = T.q, T.available, T.cells, T.epsilon, T.out
    uavs = out.shape[1]
    count = joint_moves(available, cells, s, uavs, codes)
    best, ties, first = best_joint(q, i, s, codes, count)
    explore = x < epsilon
    if not explore and ties == 1:
        code = first
    else:
        if explore:
            ties = count
            x = x / epsilon
        else:
            x = (x - epsilon) / (1.0 - epsilon)
        k = min(int(x * ties), ties - 1)
        code = -1
        for j in range(count):  # the k-th candidate in odometer order
            if explore or q[i, s, codes[j]] == best:
                if k == 0:
                    code = codes[j]
                    break
                k -= 1
    for n in range(uavs):
        out[i, n] = code % ACTIONS
        code //= ACTIONS


@jit
def team_act(T, t, state):
    lanes, uavs = state.shape
    codes = np.empty(ACTIONS ** uavs, dtype=np.int64)
    for i in range(lanes):
        choose(T, i, encode(state[i], T.cells), T.u[i, t, 0], codes)
    return T.out


@jit
def team_update(T, state, action, reward, next_state, mask):
    """eq:Qupdate on the joint transition of every lane where some UAV learns; reward = their sum."""
    q, available, cells, alpha, gamma = T.q, T.available, T.cells, T.alpha, T.gamma
    lanes, uavs = state.shape
    codes = np.empty(ACTIONS ** uavs, dtype=np.int64)
    for i in range(lanes):
        r = 0.0
        learns = False
        for n in range(uavs):
            if mask[i, n]:
                r += reward[i, n]
                learns = True
        if not learns:
            continue
        s, s2, a = encode(state[i], cells), encode(next_state[i], cells), encode(action[i], ACTIONS)
        best = best_joint(q, i, s2, codes, joint_moves(available, cells, s2, uavs, codes))[0]
        q[i, s, a] = (1.0 - alpha) * q[i, s, a] + alpha * (r + gamma * best)


@jit
def team_learn_then_act(T, t, state, action, reward, next_state, mask, alive):
    """:func:`team_update` for slot ``t``, then :func:`team_act` for slot ``t + 1`` (the engine's fast path)."""
    team_update(T, state, action, reward, next_state, mask)
    return team_act(T, t + 1, next_state)


@jit
def team_greedy(q, available, cells, state, out):
    """The first best joint move in each lane's joint state (deterministic, for analysis)."""
    lanes, uavs = state.shape
    codes = np.empty(ACTIONS ** uavs, dtype=np.int64)
    for i in range(lanes):
        s = encode(state[i], cells)
        code = best_joint(q, i, s, codes, joint_moves(available, cells, s, uavs, codes))[2]
        for n in range(uavs):
            out[i, n] = code % ACTIONS
            code //= ACTIONS
    return out


class TeamQLearning:
    """One epsilon-greedy learner per lane over the joint state and move of all its UAVs."""

    def __init__(self, spec, alpha: float, gamma: float, epsilon: float, max_table_mb: float) -> None:
        self.spec, self.alpha, self.gamma, self.epsilon = spec, float(alpha), float(gamma), float(epsilon)
        self.cells = spec.available.shape[0]
        states, actions, size = table_size(self.cells, spec.uavs)
        if size > max_table_mb * 2**20:  # a backstop: uavsim_configure refuses this before anything runs
            raise ScenarioError("<scenario>", f"plugin.{NAME}.max_table_mb", refusal(states, actions, size, max_table_mb))
        self.q = np.zeros((spec.lanes, states, actions))
        self.actions = np.zeros((spec.lanes, spec.uavs), dtype=np.int64)
        self.u = np.zeros((spec.lanes, 0, 1))  # no slot drawn before the first episode (binds the bundle)

    @property
    def u(self) -> np.ndarray:
        """The episode's uniforms ``(lanes, steps, 1)``; setting them binds the kernels' bundle anew."""
        return self._u

    @u.setter
    def u(self, u: np.ndarray) -> None:
        if u is getattr(self, "_u", None):
            return  # refilled in place: the bundle holds it already
        self._u = u
        self.bundle = team_tables(q=self.q, available=self.spec.available, cells=self.cells, u=u,
                                  epsilon=self.epsilon, out=self.actions, alpha=self.alpha, gamma=self.gamma)

    def allocate(self, region) -> None:
        pass  # the table's states are cells inside the regions: it is kept (see the module docstring)

    def begin_episode(self, episode, streams, steps) -> None:
        self.u = streams.uniform(steps, 1, out=self.u)  # one uniform per lane per slot: one decision

    def act(self, t, state, alive):
        return team_act(self.bundle, t, np.asarray(state, dtype=np.int64))

    def learn(self, t, state, action, reward, next_state, mask):
        team_update(self.bundle, state, action, reward, next_state, mask)

    def kernel(self) -> Kernel:
        """The fast path (uavsim.plugin.protocol.Mobility.kernel): learn then act in one compiled call."""
        return Kernel(team_learn_then_act, (self.bundle,))

    def greedy(self, state):
        state = np.asarray(state, dtype=np.int64)
        return team_greedy(self.q, self.spec.available, self.cells, state, np.zeros(state.shape, dtype=np.int64))


def refusal(states: int, actions: int, size: int, cap) -> str:
    return (f"{NAME} needs a Q-table of {states:,} joint states x {actions:,} joint moves = "
            f"{size / 2**20:,.1f} MiB per run, more than max_table_mb = {cap:g}")


def region_cells(scenario: Scenario) -> int:
    grid, split = scenario.world.grid, scenario.world.regions
    (l1, l2) = (grid, grid) if isinstance(grid, int) else grid
    if isinstance(split, int):
        side = int(round(split ** 0.5))
        split = (side, side)
    return (l1 // split[0]) * (l2 // split[1])


@hookimpl
def uavsim_configure(scenario, source):
    # The key itself is declared below (type and range checked by validate); the cap needs the whole scenario.
    cap = scenario.plugin.table(NAME).max_table_mb
    if scenario.strategies.mobility == NAME:
        states, actions, size = table_size(region_cells(scenario), uav_columns(scenario))
        if size > cap * 2**20:
            raise ScenarioError(source, f"plugin.{NAME}.max_table_mb", refusal(states, actions, size, cap))


def make(params):
    cap = params.get("max_table_mb", DEFAULTS["max_table_mb"])
    return lambda spec: TeamQLearning(spec, params["alpha"], params["gamma"], params["epsilon"], cap)


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", NAME, make,
                     "one centralised learner: joint cell of all UAVs, joint move, summed reward (S^N x 5^N table)")]


@hookimpl
def uavsim_addparameters(parameters):
    # alpha, gamma and epsilon are q-learning's declared [learning] keys; this plugin adds only its cap.
    parameters.add(NAME, "max_table_mb", "float", float(DEFAULTS["max_table_mb"]),
                   "largest joint Q-table allowed per run, in MiB (refused before anything runs)",
                   unit="MiB", low=0, low_open=True, high=1e9)
