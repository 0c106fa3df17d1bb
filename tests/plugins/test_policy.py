"""The mobility strategy ``policy`` (mode 5): a trained tabular policy or Q-table from a .npz file."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from conftest import run_cli
from uavsim import simulate
from uavsim.cli import main
from uavsim.physics.topology import action_tables
from uavsim.plugin.protocol import STAY, UP

SMALL = {"runs": 2, "episodes": 2, "steps": 30}
M, S, N = 9, 81, 5  # the default scenario: 9 regions of 9x9 cells, 5 UAVs


def save(path, **arrays):
    np.savez(path, **arrays)
    return str(path)


def rows_without_mode(res) -> list[str]:
    return [line.split(",", 1)[1] for line in res.csv_text().splitlines()[1:]]


@pytest.mark.slow
def test_plugins_lists_the_policy_strategy_and_mode_5():
    r = run_cli("plugins")
    assert r.returncode == 0, r.stderr
    assert any(line.split()[:3] == ["mobility", "policy", "uavsim_plugins.policy"] for line in r.stdout.splitlines())
    assert "plugin.policy.path" in r.stdout and "plugin.policy.epsilon" in r.stdout
    assert "5  (uavsim_plugins.policy):" in r.stdout and "mobility=policy" in r.stdout


def test_a_fixed_action_policy_moves_as_worked_by_hand(tmp_path):
    # Every UAV goes UP in every state: from the centre of its 9x9 region (y = 4) it moves 4 times to the
    # edge, where UP would leave the region and is taken as Stay.
    path = save(tmp_path / "up.npz", index=np.array("uav"), actions=np.full((N, S), UP))
    res = simulate(None, mode=5, sets={"plugin.policy.path": path}, **SMALL)
    assert (res.column("moves") == 4).all()
    stay = save(tmp_path / "stay.npz", index=np.array("region"), actions=np.full((M, S), STAY))
    assert (simulate(None, mode=5, sets={"plugin.policy.path": stay}, **SMALL).column("moves") == 0).all()


def test_epsilon_one_is_the_random_walk_draw_for_draw(tmp_path):
    # With epsilon = 1 every action is a uniform available one, drawn from the run's mobility stream
    # exactly as mode 4's random walk draws it: the same rows but the mode.
    path = save(tmp_path / "q.npz", index=np.array("region"), q=np.random.default_rng(1).random((M, S, 5)))
    policy = simulate(None, mode=5, sets={"plugin.policy.path": path, "plugin.policy.epsilon": 1.0}, **SMALL)
    walk = simulate(None, mode=4, **SMALL)
    assert rows_without_mode(policy) == rows_without_mode(walk)


def test_one_table_per_region_or_per_uav_is_the_same_policy(tmp_path):
    # In a static scenario each UAV keeps its region: a table per UAV copied from its region's is the same policy.
    q = np.random.default_rng(2).random((M, S, 5))
    by_region = simulate(None, mode=5, sets={"plugin.policy.path": save(tmp_path / "r.npz", index=np.array("region"),
                                                                         q=q)}, **SMALL)
    region = by_region.column("region")[0, 0].astype(int)
    by_uav = simulate(None, mode=5, sets={"plugin.policy.path": save(tmp_path / "u.npz", index=np.array("uav"),
                                                                      q=q[region])}, **SMALL)
    assert by_region.csv_text() == by_uav.csv_text()


def test_a_q_table_is_its_greedy_actions(tmp_path):
    # Q-values with one best available action per state act as the table of those actions.
    available, _ = action_tables((9, 9))
    q = np.where(available[None], np.random.default_rng(3).random((M, S, 5)), -1.0)
    by_q = simulate(None, mode=5, sets={"plugin.policy.path": save(tmp_path / "q.npz", index=np.array("region"), q=q)},
                    **SMALL)
    by_actions = simulate(None, mode=5, sets={"plugin.policy.path": save(
        tmp_path / "a.npz", index=np.array("region"), actions=q.argmax(axis=2))}, **SMALL)
    assert by_q.csv_text() == by_actions.csv_text()
    assert by_q.column("moves").sum() > 0


def _validate(capsys, *args):
    handler = signal.getsignal(signal.SIGTERM)
    try:
        code = main(["validate", *map(str, args)])
    finally:
        signal.signal(signal.SIGTERM, handler)
    return code, capsys.readouterr().err.strip()


def _forged_header(p, shape=(5 * 10**12,)):
    """A .npz whose 'q' header declares ``shape`` (40 TB by default) and holds 80 bytes."""
    import io
    import zipfile

    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("index.npy", _npy(np.array("region")))
        z.writestr("q.npy", header.getvalue() + bytes(80))


def _npy(array) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


BAD = {
    "header-40-TB": (_forged_header, "array 'q' declares shape (5000000000000,) of float64 (36.4 TiB) but holds "
                     "80 bytes"),
    "text": (lambda p: p.write_text("not an archive"), "not a .npz archive (write it with numpy.savez)"),
    "npy": (lambda p: np.save(p.with_suffix(".npy"), np.zeros(3)) or p.with_suffix(".npy").rename(p),
            "not a .npz archive (write it with numpy.savez)"),
    "states": (lambda p: np.savez(p, index=np.array("region"), q=np.zeros((M, 80, 5))),
               "'q' has 80 states per table; the scenario's regions have 9x9 = 81 cells"),
    "tables": (lambda p: np.savez(p, index=np.array("region"), q=np.zeros((8, S, 5))),
               "'q' has 8 tables; index 'region' needs one per region: 9"),
    "uav-tables": (lambda p: np.savez(p, index=np.array("uav"), actions=np.zeros((4, S), dtype=int)),
                   "'actions' has 4 tables; index 'uav' needs one per UAV: 5"),
    "shape": (lambda p: np.savez(p, index=np.array("region"), q=np.zeros((M, S))),
              "'q' has shape (9, 81); expected (9, 81, 5) (9 regions x 81 states x 5 actions)"),
    "action": (lambda p: np.savez(p, index=np.array("uav"), actions=np.full((N, S), 7)),
               "'actions' holds 7, outside 0..4 (UP, DOWN, LEFT, RIGHT, STAY)"),
    "nan": (lambda p: np.savez(p, index=np.array("region"), q=np.full((M, S, 5), np.nan)),
            "'q' holds a value that is not finite"),
    "ints": (lambda p: np.savez(p, index=np.array("region"), q=np.zeros((M, S, 5), dtype=int)),
             "'q' must hold floats, got int64"),
    "index": (lambda p: np.savez(p, index=np.array("team"), q=np.zeros((M, S, 5))),
              "'index' must be the string 'region' or 'uav'"),
    "both": (lambda p: np.savez(p, index=np.array("uav"), q=np.zeros((N, S, 5)), actions=np.zeros((N, S), dtype=int)),
             "needs exactly one of 'q' (Q-values) or 'actions' (an action per state)"),
    "extra": (lambda p: np.savez(p, index=np.array("uav"), q=np.zeros((N, S, 5)), notes=np.zeros(1)),
              "unknown array 'notes' (a policy holds 'index' and 'q' or 'actions')"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_policy_file_is_one_line_and_exit_2(case, tmp_path, capsys):
    write, reason = BAD[case]
    path = tmp_path / "policy.npz"
    write(path)
    code, err = _validate(capsys, "--mode", "5", "--set", f"plugin.policy.path={path}")
    assert code == 2
    assert err == f"uavsim: error: <command line>: plugin.policy.path: {str(path)!r}: {reason}"  # --set gave the path


@pytest.mark.slow
def test_a_bad_file_is_refused_before_compare_writes_anything(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_text("x")
    r = run_cli("compare", "--modes", "0,5", "--set", f"plugin.policy.path={bad}", "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not a .npz archive" in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_compare_with_mode_5_and_no_file_is_refused_before_any_output(tmp_path):
    r = run_cli("compare", "--modes", "0,5", "--runs", "1", "--episodes", "1", "--out", tmp_path / "out", "--quiet")
    assert r.returncode == 2
    assert r.stderr == ("uavsim: error: <command line>: --modes: mode 5: plugin.policy.path: the policy strategy needs "
                        "a policy file: set plugin.policy.path (a .npz, see docs/howto/train-agent.md#mode-5)\n")
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_policy_file_swapped_during_a_run_is_reported_as_such(tmp_path, jobs):
    """The swap_policy observer puts another file at the policy's path at every episode's end, as a user would."""
    path = save(tmp_path / "policy.npz", index=np.array("uav"), actions=np.full((N, S), UP))
    for other, reason in (
            (save(tmp_path / "stay.npz", index=np.array("uav"), actions=np.full((N, S), STAY)),
             "a valid policy, but not the one checked when the command started"),
            (save(tmp_path / "short.npz", index=np.array("uav"), actions=np.full((N, S - 1), STAY)),
             "'actions' has 80 states per table; the scenario's regions have 9x9 = 81 cells")):
        save(path, index=np.array("uav"), actions=np.full((N, S), UP))
        out = tmp_path / f"out-{len(reason)}"
        r = run_cli("run", "--mode", "5", "--set", f"plugin.policy.path={path}", "-p", "swap_policy", "--runs", "4",
                    "--batch", "1", "--jobs", jobs, "--episodes", "2", "--steps", "10", "--out", out, "--quiet",
                    env_extra={"UAVSIM_SWAP_POLICY": str(path), "UAVSIM_SWAP_WITH": other})
        assert (r.returncode, r.stderr) == (2, f"uavsim: error: <default scenario>: plugin.policy.path: the policy "
                                               f"file changed during the run: {str(path)!r}: {reason}; put the "
                                               "checked file back (finished runs are kept)\n")
        assert not (out / "episodes.csv").exists()
