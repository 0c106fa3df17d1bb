"""The authors' code as strategies (docs/model.md#authors-code): best-so-far reward, the first-index tie
rule, serial dictatorship.

Each against slots worked by hand, then whole runs through the real CLI: the rewards of a traced run
recomputed from its own trace by a plain loop, and the fast (fused) path equal to the traced one.
"""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import numpy as np
import pytest

from uavsim.cli import main
from uavsim.paper.profiles import AUTHORS_PER_MODE
from uavsim.physics.rng import MOBILITY, LaneStreams
from uavsim.physics.topology import STAY, action_tables
from uavsim.plugin.protocol import Kernel, MobilitySpec
from uavsim_plugins.allocation import serial_dictatorship
from uavsim_plugins.qlearning import QLearning
from uavsim_plugins.reward import BEST_SO_FAR_CASES, BestSoFar

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
AUTHORS = Path(__file__).resolve().parents[2] / "scenarios" / "authors-code.toml"
CONSTANTS = {name: default for name, default, _ in BEST_SO_FAR_CASES}


def spec_for(shape, lanes=1, uavs=1):
    available, nxt = action_tables(shape)
    return MobilitySpec(lanes, uavs, shape, available, nxt)


# --------------------------------------------------------------------------- best-so-far, by hand

def test_best_so_far_slots_worked_by_hand():
    # The authors' constants, and one UAV through an episode: the best so far starts at 0.
    reward = BestSoFar(CONSTANTS[k] for k in CONSTANTS)
    k = reward.begin_episode(1, 1)
    assert isinstance(k, Kernel)
    slots = [  # (rate, moved, expected reward, why)
        (0.5, True, 10.0, "moved, above the best so far (0)"),
        (0.3, True, -0.5, "moved, below 0.5"),
        (0.3, False, -0.2, "stayed, below 0.5"),
        (0.5, True, 4.0, "moved, equal to 0.5"),
        (0.5, False, 2.0, "stayed, equal to 0.5"),
        (0.5 * (1 + 1e-13), False, 2.0, "equal within 1e-12 relative"),
        (0.7, True, 10.0, "moved, above 0.5"),
        (0.6, False, -0.2, "stayed, below the new best 0.7"),
    ]
    for rate, moved, want, why in slots:
        got = k(np.array([[rate]]), np.array([[0.0]]), np.array([[moved]]))
        assert got.dtype == np.float64 and got.shape == (1, 1)
        assert got[0, 0] == want, why
    # A new episode forgets the best: a stay above 0 is the case the authors' code leaves at 0.
    k2 = reward.begin_episode(1, 1)
    assert k2(np.array([[0.2]]), np.array([[0.9]]), np.array([[False]]))[0, 0] == 0.0
    assert k2(np.array([[0.1]]), np.array([[0.9]]), np.array([[True]]))[0, 0] == -0.5


def test_best_so_far_constants_are_settable_and_lanes_are_independent():
    values = dict(CONSTANTS, moved_above=7.0, stayed_equal=-3.0, stayed_above=1.5)
    k = BestSoFar(values[n] for n in CONSTANTS).begin_episode(2, 2)
    rate = np.array([[1.0, 2.0], [0.0, 3.0]])
    moved = np.array([[True, False], [False, True]])
    np.testing.assert_array_equal(k(rate, rate, moved), [[7.0, 1.5], [-3.0, 7.0]])  # 0.0 = 0.0: stayed, equal
    np.testing.assert_array_equal(k(rate, rate, ~moved), [[-3.0, 4.0], [4.0, -3.0]])


# --------------------------------------------------------------------------- tie = "first", by hand

def test_first_tie_takes_the_first_maximal_available_action():
    # 3x3 region, state s = lx * 3 + ly; epsilon 0: every step is greedy.
    spec = spec_for((3, 3))
    agent = QLearning(spec, 0.1, 0.3, 0.0, tie="first")
    agent.begin_episode(0, LaneStreams(1, [0], MOBILITY), 4)
    alive = np.ones((1, 1), bool)
    # Fresh table (all 0): Up wherever it is available, Down on the top row (ly = 2), never Stay.
    assert agent.act(0, np.array([[4]]), alive)[0, 0] == UP      # centre
    assert agent.act(0, np.array([[2]]), alive)[0, 0] == DOWN    # (0, 2): Up and Left unavailable
    assert agent.act(0, np.array([[8]]), alive)[0, 0] == DOWN    # (2, 2)
    # Left and Stay tie at the maximum: Left, the first of the two.
    agent.q[0, 0, 4] = [-1.0, -1.0, 0.5, 0.2, 0.5]
    assert agent.act(0, np.array([[4]]), alive)[0, 0] == LEFT
    agent.q[0, 0, 4] = [-1.0, -1.0, -0.5, -0.2, 0.0]
    assert agent.act(0, np.array([[4]]), alive)[0, 0] == STAY
    # The declared fast path agrees: learn from a slot that leaves Q(4, .) unchanged, then act.
    agent.q[0, 0, 4] = [0.3, 0.3, 0.3, 0.3, 0.3]
    buf = agent.act(0, np.array([[4]]), alive)
    out = agent.kernel()(0, np.array([[0]]), buf, np.array([[0.0]]), np.array([[4]]), np.zeros((1, 1), bool), alive)
    assert out[0, 0] == UP


def test_uniform_tie_draws_among_the_maximal_actions():
    spec = spec_for((3, 3), lanes=1, uavs=400)
    agent = QLearning(spec, 0.1, 0.3, 0.0)
    agent.begin_episode(0, LaneStreams(1, [0], MOBILITY), 1)
    got = agent.act(0, np.full((1, 400), 4), np.ones((1, 400), bool))
    assert set(np.unique(got)) == {UP, DOWN, LEFT, RIGHT, STAY}


# --------------------------------------------------------------------------- serial dictatorship, by hand

def test_serial_dictatorship_worked_by_hand():
    weight = np.array([[9.0, 8.0, 7.0],   # UAV 0 takes region 10 (its best)
                       [9.5, 1.0, 1.0],   # UAV 1's best (10) is taken: of 11 and 12 (equal) the later, 12
                       [9.9, 9.9, 0.0]])  # UAV 2: only 11 is left
    assert serial_dictatorship(None, [0, 2, 4], [10, 11, 12], weight) == [10, 12, 11]
    # Index order, not weight order: a bipartite matching would give UAV 1 region 10 (total 9.5 + 8 + 7 > ...).
    assert serial_dictatorship(None, [3, 1], [5, 6], np.array([[1.0, 0.0], [2.0, 0.0]])) == [6, 5]


# --------------------------------------------------------------------------- whole runs, through the CLI

def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_traced_authors_run_pays_the_rewards_the_trace_implies(tmp_path):
    out = tmp_path / "traced"
    args = [str(AUTHORS), "--runs", "2", "--episodes", "3", "--steps", "60", "--grid", "12", "--quiet"]
    assert main(["run", *args, "--out", str(out), "--trace"]) == 0
    c = CONSTANTS
    best: dict = {}
    n = 0
    for row in _rows(out / "trace.csv"):
        key = (row["run"], row["episode"], row["uav"])
        rate, moved = float(row["rate"]), row["moved"] == "1"
        b = best.get(key, 0.0)
        margin = 1e-12 * max(abs(rate), abs(b))
        case = "above" if rate - b > margin else "below" if b - rate > margin else "equal"
        want = c[("moved_" if moved else "stayed_") + case]
        assert float(row["reward"]) == pytest.approx(want, abs=0), (key, row["slot"])
        best[key] = max(b, rate)
        n += 1
    assert n == 2 * 3 * 60 * 5
    # The fast path (fused kernels, no trace) gives the same episodes, byte for byte.
    fast = tmp_path / "fast"
    assert main(["run", *args, "--out", str(fast)]) == 0
    assert (fast / "episodes.csv").read_bytes() == (out / "episodes.csv").read_bytes()


def test_first_tie_in_a_run_every_fresh_uav_goes_up_first(tmp_path):
    out = tmp_path / "o"
    assert main(["run", str(AUTHORS), "--runs", "1", "--episodes", "1", "--steps", "2", "--grid", "12", "--quiet",
                 "--set", "learning.epsilon=0", "--out", str(out), "--trace"]) == 0
    first = [r for r in _rows(out / "trace.csv") if r["slot"] == "0"]
    assert len(first) == 5 and {r["action"] for r in first} == {"0"}


def test_the_profile_file_validates_and_names_the_authors_rules(capsys):
    assert main(["validate", str(AUTHORS)]) == 0
    s = tomllib.loads(AUTHORS.read_text())
    assert s["strategies"] == {"reward": "best-so-far"}
    # Each mode's choices, as in the reproduce profile (uavsim/paper/profiles.py); mode 2 keeps its preset.
    assert {m: {f"strategies.{k}": v for k, v in table.items()} for m, table in s["mode_strategies"].items()} == {
        m: keys for m, keys in AUTHORS_PER_MODE.items() if keys}
    assert s["mode_strategies"]["0"] == {"primary_region": "nearest-receiver",
                                         "sensing_allocation": "serial-dictatorship"}
    assert s["learning"]["tie"] == "first" and s["radio"]["fading"] == "none"


def test_plugins_lists_the_new_strategies_and_parameters(capsys):
    assert main(["plugins"]) == 0
    text = capsys.readouterr().out
    assert "best-so-far" in text and "serial-dictatorship" in text
    assert "plugin.q-learning.tie  str, default 'uniform'" in text
    for name in CONSTANTS:
        assert f"plugin.best-so-far.{name}" in text


# --------------------------------------------------------------------------- energy.depletion, by hand

def _one_uav(energy: float, relay: bool = True):
    from uavsim.engine import slotkernels as sk

    packed = sk.stacks(1, 1)
    F, B, I = packed["F"], packed["B"], packed["I"]
    I[sk.STATE] = 4  # the centre of a 3x3 region
    F[sk.ENERGY] = energy
    B[sk.ALIVE] = True
    B[sk.IS_RELAY] = relay
    return sk, F, B, I


def _slot(sk, F, B, I, action: int, clamp: bool):
    available, nxt = action_tables((3, 3))
    S = sk.slot_arrays(F=F, B=B, I=I, spectrum=np.zeros(1, dtype=bool), maps=np.full((1, 1, 9), 0.25),
                       relay=np.array([0]), available=available, next_state=nxt, move_cost=1.0, tx_cost=0.5,
                       slots_75=10**9, clamp=clamp)
    sk.start_slot(S, np.array([[action]]))
    deaths = sk.sensing_phase(S, 0)
    return deaths, float(F[sk.ENERGY, 0, 0]), bool(B[sk.MOVED, 0, 0]), bool(B[sk.ALIVE, 0, 0]), float(F[sk.RATE, 0, 0])


def test_clamps_keeps_an_empty_uav_flying_and_reads_its_moves_by_the_energy_drop():
    sk, F, B, I = _one_uav(1.2)
    # 1.2 J, Up: the move takes it to 0.2, the transmission (energy > 0) to -0.3: 1.5 J taken, > 1: moved.
    assert _slot(sk, F, B, I, UP, True) == (0, pytest.approx(-0.3), True, True, 0.25)
    # -0.3 J, Down: -1.3 after the move, the transmission sets a non-positive energy to 0: -0.3 J taken: a stay.
    assert _slot(sk, F, B, I, DOWN, True) == (0, 0.0, False, True, 0.25)
    assert int(I[sk.MOVES, 0, 0]) == 2 and int(I[sk.STATE, 0, 0]) == 4  # both moves made: (1, 1) -> (1, 2) -> (1, 1)
    # 0 J, Stay: 0 taken, a stay; still sending at its cell's rate.
    assert _slot(sk, F, B, I, STAY, True) == (0, 0.0, False, True, 0.25)
    # With energy left, the energy test is the move itself: 10 J, Right: 1.5 J taken; Stay: 0.5 J.
    sk, F, B, I = _one_uav(10.0)
    assert _slot(sk, F, B, I, RIGHT, True)[1:3] == (8.5, True)
    assert _slot(sk, F, B, I, STAY, True)[1:3] == (8.0, False)


def test_with_dies_a_uav_that_cannot_pay_dies():
    sk, F, B, I = _one_uav(1.2)
    # 1.2 J, Up: the move is paid (0.2 left), the transmission cannot be: the relay dies, sends nothing.
    deaths, energy, moved, alive, rate = _slot(sk, F, B, I, UP, False)
    assert (deaths, alive, rate) == (1, False, 0.0) and energy == pytest.approx(0.2) and moved


def test_a_clamped_run_never_dies_and_its_moves_continue(tmp_path):
    # 81x81-like exhaustion on a small world: 200 J (less after the flight) for 600 slots of 0.5 J and the moves.
    out = tmp_path / "o"
    assert main(["run", str(AUTHORS), "--runs", "1", "--episodes", "2", "--steps", "600", "--grid", "12", "--quiet",
                 "--set", "uav.energy_min=200", "--set", "uav.energy_max=210", "--out", str(out)]) == 0
    rows = _rows(out / "episodes.csv")
    assert all(int(r["transmissions"]) == 600 for r in rows)  # every UAV sent in every slot
    assert all(float(r["energy_end"]) <= 0.0 for r in rows)
    assert not (out / "events.csv").exists() or "depletion" not in (out / "events.csv").read_text()
