"""The fused slot end (uavsim.fusion) against the unfused calls, value for value."""

from functools import partial

import numba
import numpy as np
import pytest

import uavsim
from uavsim import fusion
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
    s = dict(scenario="scenarios/dynamic-relay-failure.toml", runs=2, episodes=8)
    fused, plain = uavsim.simulate(**s), unfused(uavsim.simulate, **s)
    assert fused.rows == plain.rows
    assert fused.events == plain.events and fused.allocations == plain.allocations
    assert all(np.array_equal(fused.timeline[k], plain.timeline[k]) for k in fused.timeline)


def test_only_partials_of_module_level_kernels_are_fused():
    k = partial(rate_change_kernel, 1.0, 0.0, -1.0, 1e-12)
    assert fusion.compiled(k) == (rate_change_kernel, (1.0, 0.0, -1.0, 1e-12))
    assert fusion.compiled(rate_change_kernel) is None  # nothing bound is fine, but it must be a partial
    assert fusion.compiled(partial(rate_change_kernel, beta1=1.0)) is None  # keywords do not reach numba
    assert fusion.compiled(lambda r, p, m: r) is None

    @numba.njit
    def local(rate, previous, moved):
        return rate

    assert fusion.compiled(partial(local)) is None  # not importable by name: its source cannot be hashed


def test_the_fused_kernel_is_named_after_its_strategies_sources(tmp_path):
    a = fusion.slot_end(rate_change_kernel, rate_change_kernel)
    assert a is fusion.slot_end(rate_change_kernel, rate_change_kernel)  # built once per process
    assert a.py_func.__name__.startswith("slot_end_")
    assert a.py_func.__name__ == f"slot_end_{fusion._source_hash(rate_change_kernel, rate_change_kernel)}"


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
