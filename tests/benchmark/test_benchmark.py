"""``uavsim benchmark``: the protocol (training and held-out seeds), every learner's path, the outputs and their
bytes, the oracle of the dynamic task, mode 0's gap, and bad arguments."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import uavsim
from uavsim.benchmark import frozen, output
from uavsim.benchmark.cli import main as benchmark_main
from uavsim.benchmark.run import (LEARNERS, Budget, eval_seeds, gap, oracle, region_tables, run_benchmark, score,
                                  train_tabular, validation_seeds)
from uavsim.benchmark.tasks import TASKS, Task, scenarios_folder, select
from uavsim.cli import main
from uavsim.paper.bestcell import best_cell_bound
from uavsim.viz.figures import per_episode

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
#: A task small enough for team Q-learning's joint table: 2 UAVs in 4x4-cell regions.
TINY_TOML = """name = "tiny"
seed = 1
runs = 1
episodes = 6
steps = 10
[world]
grid = 8
regions = 4
[uav]
count = 2
"""
TINY = Task("tiny", "tiny.toml", "throughput", "its cell", "a tiny world", eval_episodes=2)
BUDGET = Budget(seeds=2, eval_seeds=2, eval_runs=1, eval_episodes=2, train_episodes=6, ppo_timesteps=200,
                ppo_lanes=1, ppo_validation_episodes=1)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tasks")
    (folder / "tiny.toml").write_text(TINY_TOML)
    out = folder / "out"
    cells = run_benchmark([TINY], folder, BUDGET, out)
    return folder, out, cells


def test_held_out_seeds_are_disjoint_from_training_and_validation_seeds():
    training = set(range(1, 51))
    held = [s for k in training for s in eval_seeds(k, 3)]
    valid = [s for k in training for s in validation_seeds(k, 3)]
    assert len(set(held)) == len(held) and len(set(valid)) == len(valid)
    assert not (set(held) & training) and not (set(valid) & training) and not (set(held) & set(valid))


def test_every_learner_has_a_row_and_none_beats_the_oracle(tiny):
    folder, out, cells = tiny
    assert [c.learner for c in cells] == [learner.name for learner in LEARNERS]
    for c in cells:
        if c.learner == "PPO (SB3)" and c.note:
            assert c.note.startswith("not installed")
            continue
        assert c.note == "" and len(c.scores) == BUDGET.seeds, c.learner
        assert all(0 < s <= o * (1 + 1e-12) for s, o in zip(c.scores, c.oracles)), c.learner
    by = {c.learner: c for c in cells}
    assert by["Q-learning (mode 0)"].agent_steps == 6 * 10 * 2  # episodes x slots x UAVs of a training run
    assert by["team Q-learning"].agent_steps == 6 * 10 * 2
    assert by["constant stay"].agent_steps == 0


def test_a_fixed_learners_cell_is_its_compare_score_on_the_held_out_seeds(tiny):
    folder, out, cells = tiny
    c = next(c for c in cells if c.learner == "constant right")
    for k in (1, 2):
        seeds = eval_seeds(k, BUDGET.eval_seeds)
        want = np.mean([score(folder / "tiny.toml", s, runs=1, episodes=2, mode=0,
                              sets={"strategies.mobility": "constant-right"}) for s in seeds])
        assert c.scores[k - 1] == pytest.approx(want, rel=1e-12)
        assert c.oracles[k - 1] == pytest.approx(np.mean([oracle(folder / "tiny.toml", s, runs=1, episodes=2) for s in seeds]),
                                                 rel=1e-12)


def test_q_learnings_tables_play_as_its_greedy_policy(tiny, tmp_path):
    """The tables written for mode 5 (one per region, state by state) move the UAVs exactly as the trained agent's
    own greedy policy does: on the training seed, where each UAV serves the region it trained in, the two give the
    same score to the last bit."""
    folder, out, cells = tiny
    path = folder / "tiny.toml"
    last, steps = train_tabular(path, 1, "q-learning", 6)
    tables = region_tables(last)
    assert tables.shape == (4, 16) and not (tables == 4).all()  # it learnt to move somewhere
    np.savez(tmp_path / "q.npz", index=np.array("region"), actions=tables)
    as_tables = score(path, 1, runs=1, episodes=3, mode=5, sets={"plugin.policy.path": str(tmp_path / "q.npz")})
    frozen.keep("test-q", last.greedy.__self__)
    try:
        as_agent = score(path, 1, runs=1, episodes=3, mode=0, plugins=("uavsim.benchmark.frozen",),
                         sets={"strategies.mobility": frozen.NAME, f"plugin.{frozen.NAME}.key": "test-q"})
    finally:
        frozen.forget("test-q")
    assert as_tables == as_agent
    np.savez(tmp_path / "wrong.npz", index=np.array("region"), actions=tables[::-1].copy())
    assert score(path, 1, runs=1, episodes=3, mode=5, sets={"plugin.policy.path": str(tmp_path / "wrong.npz")}) != as_agent
    saved = np.load(out / "policies" / "tiny-q-learning-seed1.npz")
    assert str(saved["index"]) == "region" and saved["actions"].shape == (4, 16)


def test_team_q_is_played_back_from_its_kept_agent_then_forgotten(tiny):
    folder, out, cells = tiny
    assert frozen.TRAINED == {}
    with pytest.raises(uavsim.ScenarioError):
        uavsim.open_session(folder / "tiny.toml", {"strategies": {"mobility": frozen.NAME},
                                                   "plugin": {frozen.NAME: {"key": "tiny-1"}}},
                            plugins=["uavsim.benchmark.frozen"], modes=[0])


def test_a_team_q_table_too_large_is_a_note_not_a_failure(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY_TOML + "[plugin.team-q-learning]\nmax_table_mb = 0.001\n")
    team = [learner for learner in LEARNERS if learner.kind == "team-q"]
    (c,) = run_benchmark([TINY], tmp_path, BUDGET, tmp_path / "out", learners=team)
    assert c.learner == "team Q-learning" and c.note.startswith("refused: ") and c.scores == []


def test_a_tasks_ppo_factor_multiplies_ppos_agent_steps(tmp_path):
    pytest.importorskip("stable_baselines3")
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    ppo = [learner for learner in LEARNERS if learner.kind == "ppo"]
    budget = Budget(seeds=2, eval_seeds=1, eval_runs=1, eval_episodes=1, train_episodes=2, ppo_timesteps=100,
                    ppo_lanes=1, ppo_validation_episodes=1)
    (one,) = run_benchmark([TINY], tmp_path, budget, tmp_path / "one", learners=ppo)
    (three,) = run_benchmark([Task("tiny", "tiny.toml", "throughput", "its cell", "a tiny world", eval_episodes=1,
                                   ppo_factor=3)], tmp_path, budget, tmp_path / "three", learners=ppo)
    # SB3 trains whole iterations of n_steps (128) x UAVs (2) = 256 agent-steps: 100 takes one, 300 two.
    assert one.agent_steps == 256 and three.agent_steps == 512


def test_without_stable_baselines3_the_ppo_row_says_not_installed(tmp_path, monkeypatch):
    import uavsim.benchmark.run as run

    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    monkeypatch.setattr(run, "_ppo_installed", lambda: False)
    ppo = [learner for learner in LEARNERS if learner.kind == "ppo"]
    (c,) = run_benchmark([TINY], tmp_path, BUDGET, tmp_path / "out", learners=ppo)
    assert c.note.startswith("not installed") and c.scores == []
    assert "| PPO (SB3) | not installed (pip install" in output.markdown([c], [TINY], "uavsim benchmark", BUDGET)


def test_the_outputs_are_byte_stable_and_the_wall_times_apart(tiny, tmp_path):
    folder, out, cells = tiny
    again = run_benchmark([TINY], folder, BUDGET, tmp_path / "again")
    for d, cs in ((out, cells), (tmp_path / "again", again)):
        output.write_table(d, cs)
        output.write_timings(d, cs)
        output.write_markdown(d, cs, [TINY], "uavsim benchmark", BUDGET)
        output.write_figure(d, cs, [TINY])
    for name in ("table.csv", "table.md", "benchmark.png"):
        assert (out / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert tuple(rows[0]) == output.TABLE_COLUMNS and len(rows) == len(LEARNERS)
    assert not any("second" in c for c in output.TABLE_COLUMNS)
    timings = list(csv.DictReader((out / "timings.csv").open()))
    assert tuple(timings[0]) == output.TIMING_COLUMNS
    md = (out / "table.md").read_text()
    assert md.startswith("Made by `uavsim benchmark`") and all(f"| {c.learner} |" in md for c in cells)


def test_the_dynamic_tasks_oracle_does_not_depend_on_the_mobility():
    """The emergency centre re-allocates at episode starts only, where every UAV is back at its post-allocation
    cell and energy: whatever the UAVs did, the allocations, hence the oracle, are the same."""
    path = SCENARIOS / "benchmark-moving-receiver.toml"
    bounds = []
    for mobility in ("constant-stay", "random-walk", "hill-climb"):
        sess = uavsim.open_session(path, {"runs": 2, "episodes": 3, "strategies": {"mobility": mobility}}, modes=[0])
        bounds.append(next(iter(best_cell_bound(sess, [0]).values())))
    for b in bounds[1:]:
        np.testing.assert_array_equal(b, bounds[0])


def test_the_gap_is_the_oracle_minus_mode_0_per_run(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('runs = 3\nepisodes = 2\nsteps = 20\n[world]\ngrid = 12\nregions = 9\n')
    g = gap(path)
    sess = uavsim.open_session(path, modes=[0])
    res = uavsim.compare(session=sess, modes=[0])
    got = per_episode(res, "0", "throughput")
    bound = best_cell_bound(sess, [0])["0"]
    per_run = (bound - got).mean(axis=1)
    assert g["gap"] == pytest.approx(per_run.mean(), rel=1e-12)
    from scipy import stats
    assert g["half"] == pytest.approx(stats.t.ppf(0.975, 2) * per_run.std(ddof=1) / np.sqrt(3), rel=1e-9)
    assert g["share"] == pytest.approx(100 * got.mean() / bound.mean(), rel=1e-12)


def test_the_tasks_are_valid_scenario_files_found_in_the_working_directory(monkeypatch):
    assert [t.name for t in select(None)] == [t.name for t in TASKS]
    assert [t.name for t in select("moving-receiver,short-horizon")] == ["short-horizon", "moving-receiver"]
    monkeypatch.chdir(ROOT)
    assert scenarios_folder(None) == Path("scenarios") and scenarios_folder("elsewhere") == Path("elsewhere")
    for t in TASKS:
        assert main(["validate", str(SCENARIOS / t.file)]) == 0


@pytest.mark.parametrize("argv,where", [(["--seeds", "1"], "--seeds"), (["--tasks", "nope"], "--tasks"),
                                        (["--tasks", ","], "--tasks"), (["--seeds", "x"], "--seeds"),
                                        (["--gaps", "--seeds", "5"], "--seeds"), (["--gaps", "--quick"], "--quick")])
def test_bad_arguments_are_one_line_and_exit_2(argv, where, capsys):
    try:
        code = main(["benchmark", *argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("uavsim: error: <command line>: ") and where in err[0]


def test_a_missing_task_file_or_an_out_that_is_a_file_is_one_line(tmp_path, capsys):
    assert main(["benchmark", "--scenarios", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "benchmark-short-horizon.toml: file:" in err[0]
    (tmp_path / "f").write_text("")
    assert main(["benchmark", "--scenarios", str(SCENARIOS), "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0]


@pytest.mark.slow
def test_quick_writes_the_table_the_figure_and_the_markdown(tmp_path):
    """``uavsim benchmark --quick`` end to end, as CI runs it."""
    done = subprocess.run([sys.executable, "-m", "uavsim", "benchmark", "--quick", "--quiet", "--out",
                           str(tmp_path / "b")], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    for name in ("table.csv", "table.md", "tasks.md", "benchmark.png", "timings.csv", "timings.md"):
        assert (tmp_path / "b" / name).is_file()
    tasks = (tmp_path / "b" / "tasks.md").read_text()
    assert all(f"`scenarios/{t.file}`" in tasks for t in TASKS) and "20 training episodes, 2 in a held-out run" in tasks
    rows = list(csv.DictReader((tmp_path / "b" / "table.csv").open()))
    assert {r["task"] for r in rows} == {t.name for t in TASKS} and len(rows) == len(TASKS) * len(LEARNERS)
    assert (tmp_path / "b" / "table.md").read_text().startswith("Made by `uavsim benchmark --quick`")


def test_gaps_prints_a_row_per_scenario_and_refuses_a_missing_one(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('runs = 2\nepisodes = 2\nsteps = 20\n[world]\ngrid = 12\nregions = 9\n')
    assert main(["benchmark", "--gaps", str(path), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    g = gap(path)
    (row,) = [line for line in lines if line.strip().startswith("s.toml")]
    assert f"{g['gap']:,.2f} ± {g['half']:,.2f}" in row and f"{g['share']:.2f}%" in row and "2 x 2 x 20" in row
    assert main(["benchmark", "--gaps", str(tmp_path / "none.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("none.toml: file: no such scenario file")


def test_a_learner_is_paired_by_seed_with_the_best_blind_baseline_and_the_hill_climb():
    from uavsim.benchmark.run import Cell

    def cell(name, scores):
        return Cell("t", name, scores=list(scores), oracles=[100.0] * len(scores), agent_steps=1)

    cells = [cell("constant up", [50, 60, 70]), cell("constant right", [80, 90, 100]), cell("hill-climb", [95, 97, 99]),
             cell("PPO (SB3)", [82, 91, 103])]
    # against the best constant (right): differences 2, 1, 3 -> mean 2, sd 1, t(0.975, 2) = 4.303: 2 ± 2.48, noise
    m, h, word = output.paired(cells[3], cells[1])
    assert (m, word) == (2.0, "within noise") and abs(h - 4.3026527297 / 3 ** 0.5) < 1e-9
    # against the hill-climb: -13, -6, 4 ... lower only if the interval leaves out 0
    assert output.paired(cells[3], cells[2])[2] == "within noise"
    assert output.paired(cell("x", [96, 98, 100]), cells[2])[2] == "higher"
    line = output.paired_lines(cells, ["t"])[-1]
    assert line.startswith("| PPO (SB3) | − constant right: +2.0 ± 2.5 (**within noise**); − hill-climb:"), line
    assert not any(row.startswith("| constant") for row in output.paired_lines(cells, ["t"]))
