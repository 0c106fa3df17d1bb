"""Tabular Q-learning at every UAV (eq:policy, eq:Qupdate, eq:epsgreedy), batched over lanes.

One Q-table per UAV per lane, ``(lanes, uavs, states, 5)``, zero at the start
of each run and kept from episode to episode. Unavailable actions (leaving the
region) are never chosen and left out of ``max_a' Q(s', a')``. Ties between
equal Q-values break uniformly at random (docs/model.md#learning), or, with ``tie = "first"``,
to the first of them in the order Up, Down, Left, Right, Stay (the authors'
code: ``np.argmax`` over the available actions). Both rules use the same one
uniform per UAV per slot, so the exploration draws are the same.

The per-slot work is compiled with numba (cached on disk) and declared to the
engine through :meth:`QLearning.kernel`, so that it runs fused with the slot.
The kernels take the agent's tables and episode constants as one bundle
(:class:`QTables`), then only what changes from call to call.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from uavsim import Kernel, Strategy, hookimpl
from uavsim.physics.transcendental import power

jit = numba.njit(cache=True, nogil=True)


@structref.register
class QTablesType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class QTables(structref.StructRefProxy):
    """An agent's Q-tables, action table, episode draws and constants: the kernels' one fixed argument.

    Made by :func:`q_tables` (by name); the arrays are the agent's own, changed in place. A numba
    structref: a kernel reads its fields by name, and numba passes it from Python about as fast as
    one array (the eight values it replaces each cost their own unboxing).
    """


#: The bundle's fields, in the order numba stores them: name -> what it holds.
FIELDS = {
    "q": "float (lanes, uavs, cells, 5): the Q-tables",
    "available": "bool (cells, 5): which actions stay inside the region",
    "u": "float (lanes, steps, uavs): the episode's uniforms, one per UAV per slot",
    "epsilon": "the episode's exploration probability (float)",
    "tie_first": "greedy ties to the first action (the authors' code) rather than uniform (bool)",
    "out": "int64 (lanes, uavs): the actions buffer the kernels write and return",
    "alpha": "learning rate (float)",
    "gamma": "discount factor (float)",
}
structref.define_proxy(QTables, QTablesType, list(FIELDS))


@jit
def _new_q_tables(*fields):
    return QTables(*fields)


def q_tables(**fields) -> QTables:
    """The bundle of :data:`FIELDS`, given by name (the arrays themselves, never copies)."""
    if set(fields) != set(FIELDS):
        raise TypeError(f"q_tables() needs exactly {', '.join(FIELDS)}; got {', '.join(fields)}")
    return _new_q_tables(*(fields[name] for name in FIELDS))


@jit
def pick(mask, u):
    """Index of a uniformly chosen true entry of ``mask`` (5 actions), using ``u`` in [0, 1)."""
    count = 0
    for a in range(mask.shape[0]):
        count += mask[a]
    k = min(int(u * count), count - 1)
    for a in range(mask.shape[0]):
        if mask[a]:
            if k == 0:
                return a
            k -= 1
    return -1  # no candidate: the region has no available action (cannot happen, Stay always is)


@jit
def epsilon_greedy(T, state, t):
    """eq:epsgreedy for every UAV of every lane, from one uniform ``T.u[lane, t, uav]`` each, into ``T.out``.

    ``u < epsilon`` explores, and ``u / epsilon`` then picks uniformly among
    the available actions; otherwise ``(u - epsilon) / (1 - epsilon)`` picks
    uniformly among the greedy ones (``tie_first``: the first greedy one). Each is
    uniform on [0, 1) given the branch, so one draw does the work of two.

    Returns nothing: the caller holds ``T.out`` (an array read out of a bundle is a new Python object
    each call, measured at about 0.4 us more than returning nothing).
    """
    q, available, u, epsilon, tie_first, out = T.q, T.available, T.u, T.epsilon, T.tie_first, T.out
    lanes, uavs = state.shape
    cand = np.zeros(5, dtype=np.bool_)
    for i in range(lanes):
        for n in range(uavs):
            s = state[i, n]
            x = u[i, t, n]
            if x < epsilon:
                for a in range(5):
                    cand[a] = available[s, a]
                x = x / epsilon
            else:
                best = -np.inf
                for a in range(5):
                    if available[s, a] and q[i, n, s, a] > best:
                        best = q[i, n, s, a]
                for a in range(5):
                    cand[a] = available[s, a] and q[i, n, s, a] == best
                x = 0.0 if tie_first else (x - epsilon) / (1.0 - epsilon)
            out[i, n] = pick(cand, x)


@jit
def q_update(T, state, action, reward, next_state, mask):
    """eq:Qupdate where ``mask``: ``Q(s,a) <- (1-alpha) Q(s,a) + alpha (r + gamma max_a' Q(s',a'))``."""
    q, available, alpha, gamma = T.q, T.available, T.alpha, T.gamma
    lanes, uavs = state.shape
    for i in range(lanes):
        for n in range(uavs):
            if not mask[i, n]:
                continue
            s2 = next_state[i, n]
            best = -np.inf
            for a in range(5):
                if available[s2, a] and q[i, n, s2, a] > best:
                    best = q[i, n, s2, a]
            s, a = state[i, n], action[i, n]
            q[i, n, s, a] = (1.0 - alpha) * q[i, n, s, a] + alpha * (reward[i, n] + gamma * best)


@jit
def best_available(q, i, n, s, available):
    """``(max, count, first)`` of ``Q(s, .)`` of UAV ``n`` of lane ``i`` over the actions available in ``s``:
    the maximum, how many actions reach it, and the first that does.

    (Scalar indexing only: an array view per call would cost reference
    counting in the innermost loop.)
    """
    best = -np.inf
    ties = 0
    first = -1
    for a in range(5):
        if available[s, a]:
            v = q[i, n, s, a]
            if v > best:
                best = v
                ties = 1
                first = a
            elif v == best:
                ties += 1
    return best, ties, first


@jit
def learn_then_act(T, t, state, action, reward, next_state, mask, alive):
    """:func:`q_update` for slot ``t``, then :func:`epsilon_greedy` for slot ``t + 1``, in one pass.

    Both read the row of ``Q(s', .)``: its maximum (and how many actions reach
    it) is found once per UAV, and again only when the update changed that row
    (the UAV stayed, ``s == s'``). A greedy step with a single best action
    takes it without a second pass, and so does a greedy step under
    ``tie_first`` (the first action that reaches the maximum). The results equal
    the two functions called one after the other.
    """
    q, available, alpha, gamma, u = T.q, T.available, T.alpha, T.gamma, T.u
    epsilon, tie_first, out = T.epsilon, T.tie_first, T.out
    lanes, uavs = state.shape
    for i in range(lanes):
        for n in range(uavs):
            s2 = next_state[i, n]
            best, ties, first = best_available(q, i, n, s2, available)
            if mask[i, n]:
                s, a0 = state[i, n], action[i, n]
                q[i, n, s, a0] = (1.0 - alpha) * q[i, n, s, a0] + alpha * (reward[i, n] + gamma * best)
                if s == s2:
                    best, ties, first = best_available(q, i, n, s2, available)
            x = u[i, t + 1, n]
            explore = x < epsilon
            if not explore and (ties == 1 or tie_first):
                out[i, n] = first
                continue
            if explore:
                ties = 0
                for a in range(5):
                    ties += available[s2, a]
                x = x / epsilon
            else:
                x = (x - epsilon) / (1.0 - epsilon)
            k = min(int(x * ties), ties - 1)
            for a in range(5):
                if available[s2, a] and (explore or q[i, n, s2, a] == best):
                    if k == 0:
                        out[i, n] = a
                        break
                    k -= 1
    return out


@jit
def greedy_first(q, available, state, out):
    """The greedy action, first index among ties (deterministic, for analysis)."""
    lanes, uavs = state.shape
    for i in range(lanes):
        for n in range(uavs):
            s = state[i, n]
            best = -np.inf
            for a in range(5):
                if available[s, a] and q[i, n, s, a] > best:
                    best = q[i, n, s, a]
                    out[i, n] = a
    return out


#: The greedy step's rules for equal Q-values: uniformly at random (docs/model.md#learning), or the first
#: (the authors' code).
TIES = ("uniform", "first")


def epsilon_schedule(epsilon: float, decay: float, floor: float, episode: int) -> float:
    """Exploration in episode ``episode`` of a run (docs/model.md#learning): ``max(floor, epsilon * decay^episode)``.

    With ``decay = 1`` (the default, the paper's constant epsilon) it is
    ``epsilon`` exactly, so runs without decay keep every byte. The power is
    uavsim's, correctly rounded, not the C library's (the same bits on every machine).
    """
    return max(float(floor), float(epsilon) * float(power(float(decay), float(int(episode)))))


class QLearning:
    """epsilon-greedy tabular Q-learning for a batch of lanes.

    epsilon is fixed for an episode (:func:`epsilon_schedule`), so it reaches
    the compiled kernels as one more bound scalar: the fast path is unchanged.
    """

    def __init__(self, spec, alpha: float, gamma: float, epsilon: float, epsilon_decay: float = 1.0,
                 epsilon_min: float = 0.0, tie: str = "uniform") -> None:
        if tie not in TIES:
            raise ValueError(f"tie must be one of {', '.join(TIES)}, got {tie!r}")
        self.spec, self.alpha, self.gamma, self.epsilon = spec, float(alpha), float(gamma), float(epsilon)
        self.tie, self.first = tie, tie == "first"
        self.base_epsilon, self.epsilon_decay, self.epsilon_min = self.epsilon, float(epsilon_decay), float(epsilon_min)
        self.q = np.zeros((spec.lanes, spec.uavs, spec.available.shape[0], 5))
        self.actions = np.zeros((spec.lanes, spec.uavs), dtype=np.int64)
        self.region = None
        self.saved: dict = {}  # (lane, uav, region) -> the Q-table of a region the UAV has left
        self.u = np.zeros((spec.lanes, 0, spec.uavs))  # no slot drawn before the first episode
        self.bind()

    def bind(self) -> None:
        """The kernels' bundle, made again whenever ``u`` or ``epsilon`` is replaced (at an episode's start).

        (The same bundle from episode to episode lets the engine keep its own, made from it, as well.)"""
        self.bundle = q_tables(q=self.q, available=self.spec.available, u=self.u, epsilon=self.epsilon,
                               tie_first=self.first, out=self.actions, alpha=self.alpha, gamma=self.gamma)

    def allocate(self, region) -> None:
        """New regions: a UAV keeps one Q-table per region it has served and resumes it on return."""
        region = np.asarray(region)
        if self.region is not None:
            for lane, uav in zip(*np.nonzero(region != self.region)):
                old, new = int(self.region[lane, uav]), int(region[lane, uav])
                if old >= 0:
                    self.saved[(lane, uav, old)] = self.q[lane, uav].copy()
                self.q[lane, uav] = self.saved.pop((lane, uav, new), 0.0) if new >= 0 else 0.0
        self.region = region.copy()

    def begin_episode(self, episode, streams, steps) -> None:
        epsilon = epsilon_schedule(self.base_epsilon, self.epsilon_decay, self.epsilon_min, episode)
        # One draw per lane per episode: a uniform for every slot and UAV (see epsilon_greedy).
        u = streams.uniform(steps, self.spec.uavs, out=self.u)
        if u is not self.u or epsilon != self.epsilon:  # else the bundle holds them already (refilled in place)
            self.u, self.epsilon = u, epsilon
            self.bind()

    def act(self, t, state, alive):
        epsilon_greedy(self.bundle, state, t)
        return self.actions

    def learn(self, t, state, action, reward, next_state, mask):
        q_update(self.bundle, state, action, reward, next_state, mask)

    def kernel(self) -> Kernel:
        """The fast path (uavsim.plugin.protocol.Mobility.kernel): learn from slot ``t`` and choose the actions of
        ``t + 1`` in one compiled call, with this episode's bundle bound."""
        return Kernel(learn_then_act, (self.bundle,))

    def greedy(self, state):
        return greedy_first(self.q, self.spec.available, np.asarray(state, dtype=np.int64),
                            np.zeros(np.shape(state), dtype=np.int64))


def make(params):
    return lambda spec: QLearning(spec, params["alpha"], params["gamma"], params["epsilon"],
                                  params.get("epsilon_decay", 1.0), params.get("epsilon_min", 0.0),
                                  params.get("tie", "uniform"))


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", "q-learning", make,
                     "epsilon-greedy tabular Q-learning per UAV (alpha, gamma, epsilon and its decay from [learning])")]


@hookimpl
def uavsim_addparameters(parameters):
    # shared="learning": the keys may also be given in the [learning] table, where they lived before.
    add = parameters.add
    add("q-learning", "alpha", "float", 0.1, "learning rate (eq:Qupdate)", low=0, high=1, low_open=True,
        interval=True, shared="learning")
    add("q-learning", "gamma", "float", 0.3, "discount factor (eq:Qupdate)", low=0, high=1, high_open=True,
        interval=True, shared="learning")
    add("q-learning", "epsilon", "float", 0.1, "exploration probability (eq:epsgreedy)", low=0, high=1,
        interval=True, shared="learning")
    # the optional schedule (docs/model.md#learning): epsilon_e = max(epsilon_min, epsilon * epsilon_decay^e);
    # decay 1 = the paper.
    add("q-learning", "epsilon_decay", "float", 1.0, "per-episode factor of epsilon; 1 = constant (the paper)",
        low=0, high=1, low_open=True, interval=True, shared="learning")
    add("q-learning", "epsilon_min", "float", 0.0, "floor of the decaying epsilon, in [0, epsilon]", low=0, high=1,
        interval=True, shared="learning",
        relation=lambda v, table: None if v <= table["epsilon"] else f"must not exceed learning.epsilon ({table['epsilon']:g})")
    add("q-learning", "tie", "str", "uniform", "greedy step among equal Q-values: 'uniform' "
        "(docs/model.md#learning) or 'first' (Up, Down, Left, Right, Stay: the authors' code)", shared="learning",
        check=lambda v: None if v in TIES else f"must be one of {', '.join(map(repr, TIES))}")
