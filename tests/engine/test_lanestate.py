"""The batch's parts (uavsim.engine.lanestate): the slot arrays by LAYOUT name, the episode reset, the dynamicity level."""

import numpy as np
import pytest

from uavsim import load
from uavsim.engine import slotkernels
from uavsim.engine.lanestate import AllocationState, Fleet, SlotState


def test_every_layout_row_is_an_attribute_viewing_its_stack():
    s = SlotState(3, 4)
    for stack, rows in slotkernels.LAYOUT.items():
        packed = getattr(s, stack)
        for k, (name, _) in enumerate(rows):
            row = getattr(s, name)
            assert row.shape == (3, 4) and row.dtype == slotkernels.DTYPES[stack]
            row[1, 2] = 1
            assert packed[k, 1, 2] == 1  # a view, not a copy: the kernels see what the engine writes


def test_reset_restores_the_start_and_clears_the_sums_but_failed_uavs_stay_dead():
    s = SlotState(1, 3)
    fleet = Fleet(1, 3, 3, np.zeros((3, 2), dtype=np.int64), np.array([10.0, 20.0, 30.0]), s.energy, s.alive)
    fleet.place(0, np.zeros((3, 2), dtype=np.int64), np.array([4, 5, 6]), np.array([9.0, 19.0, 29.0]),
                np.array([True, True, True]))
    s.place(0, fleet, 0)
    s.throughput[:] = 7.0
    s.moves[:] = 3
    s.state[:] = 0
    s.energy[:] = 1.0
    fleet.fail(0, 1)
    s.reset(fleet)
    assert s.state.tolist() == [[4, 5, 6]]
    assert s.energy.tolist() == [[9.0, 19.0, 29.0]]
    assert s.alive.tolist() == [[True, False, True]]
    assert not s.throughput.any() and not s.moves.any()


def test_dynamicity_level_hand_worked():
    nodes = {"pt": np.array([0.0, 0.0, 0.0]), "pr": np.array([3.0, 0.0, 0.0]), "ec": np.array([1.0, 1.0, 0.0])}
    c = AllocationState(1, 2, nodes, np.array([1.0, 1.0]))

    class A:  # an allocation that tasked both UAVs
        region = np.array([0, 1])
    c.allocations[0] = A()
    c.mark_baseline(0)
    c.set_priority(0, np.array([3.0, 1.0]))  # TV((.5, .5), (.75, .25)) = 0.25
    c.move_node(0, "pt", np.array([3.0, 4.0, 0.0]))  # moved 5 cells; grid 6 x 8: diagonal 10
    c.fleet_changed(0)  # 1 change of 2 allocated UAVs
    w = load({"dynamics": {"w_priority": 1.0, "w_displacement": 2.0, "w_fleet": 4.0}}).dynamics
    assert c.dynamicity(0, w, (6, 8)) == pytest.approx(0.25 + 2.0 * 5 / 10 + 4.0 * 1 / 2)


def test_the_batch_holds_parts_not_their_arrays():
    # Each array lives in one part; the batch does not re-export them under its own names.
    import uavsim
    from uavsim.engine.batch import Batch, build_world
    from uavsim.plugin.registry import choose
    from uavsim.io.results import Results
    sess = uavsim.open_session({"runs": 2, "episodes": 1, "steps": 3})
    s = sess.scenario
    b = Batch(s, build_world(s), choose(sess.registry, s), [0, 1], sess.pm.hook, Results(s, labels=["x"]))
    rows = {name for rows in slotkernels.LAYOUT.values() for name, _ in rows}
    parts = {"region", "relay", "priority", "nodes", "home", "joined", "failed", "maps", "start_state", "F", "B", "I"}
    assert not (rows | parts) & set(vars(b))
    assert b.view.state.base is not None and np.shares_memory(b.view.state, b.slots.state)
