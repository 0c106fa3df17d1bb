"""The fused slot end (uavsim.engine.fusion) against the unfused calls, value for value."""

from functools import partial
from pathlib import Path

import numba
import numpy as np
import pytest

import uavsim
from uavsim.engine import fusion
from uavsim_plugins.reward import rate_change_kernel


@pytest.fixture
def unfused(monkeypatch):
    def run(fn, *args, **kw):
        monkeypatch.setattr(fusion, "ENABLED", False)
        try:
            return fn(*args, **kw)
        finally:
            monkeypatch.setattr(fusion, "ENABLED", True)
    return run


@pytest.mark.parametrize("mode", [0, 1, 2, 3, 4])
def test_fused_and_unfused_slots_give_the_same_rows(mode, unfused):
    # Low energies: UAVs die moving and sending, relays included, inside the fused kernel.
    s = {"mode": mode, "runs": 4, "episodes": 3, "steps": 40, "world": {"grid": 12, "regions": 9},
         "uav": {"count": 5, "energy_min": 20.0, "energy_max": 50.0}, "energy": {"flight_j": 0.0}}
    fused = uavsim.simulate(s)
    plain = unfused(uavsim.simulate, s)
    assert fused.rows == plain.rows
    sent = fused.column("transmissions")
    assert 0 < (sent < 40).sum() < sent.size  # some UAVs died, not all


def test_fused_dynamic_run_equals_unfused(unfused):
    s = dict(scenario=Path(__file__).resolve().parents[2] / "scenarios" / "dynamic-relay-failure.toml", runs=2, episodes=8)
    fused, plain = uavsim.simulate(**s), unfused(uavsim.simulate, **s)
    assert fused.rows == plain.rows
    assert fused.events == plain.events and fused.allocations == plain.allocations
    assert all(np.array_equal(fused.timeline[k], plain.timeline[k]) for k in fused.timeline)


def test_only_declared_kernels_of_module_level_functions_are_fused():
    k = uavsim.Kernel(rate_change_kernel, (1.0, 0.0, -1.0, 1e-12))
    assert fusion.compiled(k) == (rate_change_kernel, (1.0, 0.0, -1.0, 1e-12))
    assert fusion.compiled(None) is None  # nothing declared: the unfused path
    with pytest.raises(fusion.KernelError, match="expected a uavsim.Kernel"):
        fusion.compiled(partial(rate_change_kernel, 1.0, 0.0, -1.0, 1e-12))  # guessing is over: declare it
    with pytest.raises(fusion.KernelError, match="not a numba.njit function"):
        fusion.compiled(uavsim.Kernel(lambda r, p, m: r))

    @numba.njit
    def local(rate, previous, moved):
        return rate

    with pytest.raises(fusion.KernelError, match="not a module-level function"):
        fusion.compiled(uavsim.Kernel(local))  # not importable by name: its source cannot be hashed


def test_the_cache_key_follows_every_compiled_helper_in_any_file():
    from uavsim.engine import slotkernels
    from uavsim_plugins import qlearning, randomwalk

    # random-walk's kernel calls walk (its file), which calls pick from qlearning.py.
    called = fusion._called(randomwalk.walk_next)
    assert randomwalk.walk in called and qlearning.pick in called
    # The engine's end_slot calls the slot physics through module attributes.
    assert slotkernels.move in fusion._called(slotkernels.end_slot)
    assert qlearning.best_available in fusion._called(qlearning.learn_then_act)


def test_a_kernel_with_the_wrong_result_type_is_refused_before_the_first_slot():
    with pytest.raises(fusion.KernelError, match="returns array\\(float64, 2d, C\\) as actions; expected a 2-D int64"):
        fusion.returns_array(rate_change_kernel, (1.0, 0.0, -1.0, 1e-12, np.zeros((2, 3)), np.zeros((2, 3)),
                                                  np.zeros((2, 3), bool)), np.int64, "actions")
    with pytest.raises(fusion.KernelError, match="does not compile with the engine's arrays"):
        fusion.returns_array(rate_change_kernel, (1.0, np.zeros((2, 3))), np.float64, "rewards")


def test_the_fused_kernel_is_named_after_its_strategies_sources(tmp_path):
    a = fusion.slot_end(rate_change_kernel, rate_change_kernel)
    assert a is fusion.slot_end(rate_change_kernel, rate_change_kernel)  # built once per process
    assert a.py_func.__name__.startswith("slot_end_")
    from uavsim.engine import slotkernels
    tag = fusion._source_hash(rate_change_kernel, rate_change_kernel, slotkernels.sensing_phase, slotkernels.end_slot)
    assert a.py_func.__name__ == f"slot_end_{tag}"


def test_a_third_party_compiled_reward_is_fused_and_changes_nothing(monkeypatch, unfused):
    import rate_difference

    built = []
    real = fusion.slot_end
    monkeypatch.setattr(fusion, "slot_end", lambda r, m: built.append((r, m)) or real(r, m))
    s = {"runs": 3, "episodes": 2, "steps": 30, "world": {"grid": 12, "regions": 9},
         "strategies": {"reward": "rate-difference"}, "plugin": {"rate-difference": {"scale": 2.0}}}
    fused = uavsim.simulate(s, plugins=["rate_difference"])
    assert {r for r, _ in built} == {rate_difference.rate_difference_kernel}
    plain = unfused(uavsim.simulate, s, plugins=["rate_difference"])
    assert fused.rows == plain.rows
    assert fused.rows != uavsim.simulate({**s, "strategies": {}, "plugin": {}}).rows  # the reward was really used


def test_a_plain_python_reward_runs_unfused_with_the_same_results(monkeypatch):
    s = {"runs": 2, "episodes": 2, "steps": 30, "world": {"grid": 12, "regions": 9},
         "strategies": {"reward": "rate-difference"}}
    fused = uavsim.simulate(s, plugins=["rate_difference"])
    monkeypatch.setattr(fusion, "slot_end", lambda r, m: pytest.fail("a lambda reward must not be fused"))
    s["strategies"]["reward"] = "rate-difference-numpy"
    assert fused.rows == uavsim.simulate(s, plugins=["rate_difference"]).rows


@numba.njit(cache=False)
def _scaled_sum(a, fixed, t):
    return a.sum() * fixed[0] + fixed[1] * t


def test_bound_calls_the_compiled_entry_point_the_dispatcher_would_pick():
    # fusion.bound looks the fused kernel's entry point up once an episode instead of numba typing the
    # arguments every slot: the same overload, the same result, found again for arguments of the same types
    a = np.arange(5.0)
    call = fusion.bound(_scaled_sum, a, (2.0, 3))
    assert call(7) == _scaled_sum(a, (2.0, 3), 7) == 41.0
    assert fusion.bound(_scaled_sum, np.ones(3), (0.5, 1)).func is call.func
    assert len(_scaled_sum.overloads) == 1
    other = fusion.bound(_scaled_sum, np.arange(3), (2.0, 3))  # int64 array: another overload
    assert other.func is not call.func and other(1) == 9.0 and len(_scaled_sum.overloads) == 2
