"""The training side of uavsim: observation variants, the vector env on the lanes, SuperSuit's and
SB3's views, render() and policy objects back in ``compare``.

* every observation variant passes PettingZoo's API and seed tests and Gymnasium's space and observation
  checks; normalised observations are in [0, 1], with finite bounds, by the documented formulas;
* lane ``i`` of ``vector_env(R)`` gives the trajectories of ``parallel_env`` reset with the same seed and
  ``options={"run": i}``, driven with the same actions, episode rows included;
* ``black_death(env)`` ends episodes at truncation for SuperSuit; the SB3 view marks dones and timeouts;
* ``render()`` draws the frame that ``uavsim animate`` draws of the same slot;
* a policy registered by a plugin, evaluated by ``compare`` (mode 6), gives the episodes of the same policy
  driven through the env.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from gymnasium.utils.passive_env_checker import check_action_space, check_obs, check_observation_space
from pettingzoo.test import parallel_api_test, parallel_seed_test

import linear_policy
from conftest import run_cli
from test_env import RELAY_FAILURE, SHORT_EVENTS, drive_with_q_learning
from uavsim.env import FIELDS, black_death, parallel_env
from uavsim.engine.observations import RATE_SCALE
from uavsim.env import vector_env

VARIANTS = [("dict", False), ("dict", True), ("box", False), ("box", True)]
# A world where UAVs run out of energy within an episode: terminations happen.
DEPLETING = dict(uavs=4, grid=12, regions=4, sets={"uav.energy_min": 10.0, "uav.energy_max": 40.0,
                                                   "energy.flight_j": 0.5})


@pytest.mark.parametrize("observation,normalize", VARIANTS)
def test_every_observation_variant_passes_pettingzoo_and_gymnasium_checks(observation, normalize):
    make = lambda: parallel_env(steps=50, observation=observation, normalize=normalize)  # noqa: E731
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        parallel_api_test(make(), num_cycles=120)
        parallel_seed_test(make)
        env = make()
        for a in env.possible_agents:
            check_observation_space(env.observation_space(a))
            check_action_space(env.action_space(a))
        obs, _ = env.reset(seed=4)
        g = np.random.default_rng(0)
        while env.agents:
            for a in obs:
                check_obs(obs[a], env.observation_space(a), "step")
            obs, *_ = env.step({a: int(g.integers(5)) for a in env.agents})
    if normalize:  # finite bounds, in [0, 1], and nothing warned (Gymnasium warns about infinite bounds)
        space = env.observation_space("uav_0")
        box = space["observation"] if observation == "dict" else space
        assert np.isfinite(box.low).all() and np.isfinite(box.high).all()
        assert box.low.min() == 0.0 and box.high.max() == 1.0
        assert not seen, [str(w.message) for w in seen]


def test_normalised_observations_follow_the_documented_formulas():
    raw = parallel_env(steps=20)
    norm = parallel_env(steps=20, normalize=True)
    o1, _ = raw.reset(seed=9)
    o2, _ = norm.reset(seed=9)
    space = raw.observation_space("uav_0")["observation"]
    for _ in range(10):
        for a in o1:
            r, n = o1[a]["observation"], o2[a]["observation"]
            # cell / 80, x / 8, y / 8, role / 2, (region + 1) / 9, energy / 5,000 J, rate / (rate + 4)
            expected = [r[0] / 80, r[1] / 8, r[2] / 8, r[3] / 2, (r[4] + 1) / 9, r[5] / 5000.0,
                        r[6] / (r[6] + RATE_SCALE)]
            np.testing.assert_allclose(n, expected, rtol=1e-6)
            assert (o1[a]["action_mask"] == o2[a]["action_mask"]).all()
        actions = {a: 0 for a in raw.agents}
        o1, *_ = raw.step(actions)
        o2, *_ = norm.step(actions)
    assert space.high[FIELDS.index("energy")] == 5000.0 and space.high[FIELDS.index("rate")] == np.inf


def lanes_of_parallel_envs(R, seed, plan, make_env, steps):
    """What R separate parallel_envs (run i each) return under ``plan[t][i]``: per lane a list of steps.

    A lane of the vector env whose UAVs have all terminated waits for the episode's end (its slots go on,
    nothing moves); the parallel env played them out at once: those steps are ``("wait",)``.
    """
    out = []
    for i in range(R):
        env = make_env()
        obs, _ = env.reset(seed=seed, options={"run": i})
        record, slot = [("reset", obs)], 0
        for actions in plan:
            if slot == steps:
                obs, _ = env.reset()
                record.append(("reset", obs))
                slot = 0
            slot += 1
            if not env.agents:
                record.append(("wait",))
                continue
            obs, rew, term, trunc, infos = env.step({a: int(actions[i, int(a[4:])]) for a in env.agents})
            record.append(("step", obs, rew, term, trunc, infos))
        out.append((record, env.results()))
    return out


def same(a, b) -> bool:
    if isinstance(a, dict):
        return all(np.array_equal(a[k], b[k]) for k in a)
    return np.array_equal(a, b)


@pytest.mark.parametrize("case", ["depleting-box", "relay-failure-dict"])
def test_each_lane_of_the_vector_env_is_a_parallel_env_of_its_run(case):
    R, steps = 3, 30
    if case == "depleting-box":
        kw = dict(steps=steps, episodes=2, observation="box", normalize=True, **DEPLETING)
        scenario = None
    else:
        kw = dict(steps=40, episodes=3, sets={"events": SHORT_EVENTS})
        scenario, steps = RELAY_FAILURE, 40
    venv = vector_env(R, scenario, **kw)
    n = venv.uavs
    plan = np.random.default_rng(1).integers(0, 5, (kw["episodes"] * steps, R, n))
    obs, info = venv.reset(seed=5)
    lanes = lanes_of_parallel_envs(R, 5, plan, lambda: parallel_env(scenario, **kw), steps)
    vsteps = [("reset", obs, info)]
    for actions in plan:
        obs, rewards, term, trunc, info = venv.step(actions)
        vsteps.append(("step", info.get("final_obs", obs), rewards, term, trunc, info))
        if "final_obs" in info:
            vsteps.append(("reset", obs, info))
    assert vsteps.pop()[0] == "reset"  # after the last slot: the next R runs (a parallel_env resets when asked)
    for i, (steps_i, results) in enumerate(lanes):
        assert len(steps_i) == len(vsteps)
        for k, (mine, theirs) in enumerate(zip(vsteps, steps_i)):
            if theirs[0] == "wait":  # every UAV of this lane has terminated: zeros, reward 0, terminated
                _, o, rewards, term, trunc, info = mine
                fields = o["observation"][i] if isinstance(o, dict) else o[i, :, :len(FIELDS)]
                assert term[i].all() and not trunc[i].any() and not rewards[i].any() and not fields.any()
                continue
            assert mine[0] == theirs[0]
            sub = (lambda x: {key: v[i] for key, v in x.items()}) if isinstance(mine[1], dict) else (lambda x: x[i])
            view = sub(mine[1])
            active = mine[2]["active"][i] if mine[0] == "reset" else None
            for a, o in theirs[1].items():
                u = int(a[4:])
                assert same(o, {key: v[u] for key, v in view.items()} if isinstance(view, dict) else view[u]), (i, k, a)
            if mine[0] == "reset":
                assert sorted(theirs[1]) == [f"uav_{u}" for u in np.flatnonzero(active)]
                continue
            _, _, rewards, term, trunc, info = mine
            _, _, rew, te, tr, infos = theirs
            for a in rew:
                u = int(a[4:])
                assert rewards[i, u] == np.float32(rew[a]) and term[i, u] == te[a] and trunc[i, u] == tr[a]
                assert info["learns"][i, u] == infos[a]["learns"]
            gone = set(venv.possible_agents) - set(rew)  # no agent: terminated, zero observation, reward 0
            for a in gone:
                u = int(a[4:])
                assert term[i, u] and rewards[i, u] == 0 and not trunc[i, u] and not info["learns"][i, u]
        rows = {k: v for k, v in venv.results().rows.items() if k[1] == i}
        assert rows == results.rows and rows
    if case == "depleting-box":
        assert any(s[0] == "step" and s[3].any() for s in vsteps)  # terminations did happen


def test_vector_env_conventions():
    venv = vector_env(4, steps=5, episodes=2)
    assert venv.metadata.get("autoreset_mode") is not None
    assert venv.observation_space["observation"].shape == (4, 5, 7)
    assert venv.action_space.shape == (4, 5)
    obs, info = venv.reset(seed=2)
    assert venv.observation_space.contains(obs) and info["active"].all()
    for t in range(5):
        obs, rewards, term, trunc, info = venv.step(np.full((4, 5), 4))
        assert rewards.shape == term.shape == trunc.shape == (4, 5)
    assert trunc.all() and not term.any() and "final_obs" in info  # the end: truncated, autoreset at once
    assert venv.observation_space.contains(obs) and venv.observation_space.contains(info["final_obs"])
    assert sorted({(k[1], k[2]) for k in venv.results().rows}) == [(r, 0) for r in range(4)]
    with pytest.raises(ValueError, match="share its topology"):
        venv.reset(seed=[1, 2, 3, 4])
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((4, 4), dtype=int))
    with pytest.raises(ValueError, match="Discrete"):
        venv.step(np.full((4, 5), 5))


@pytest.mark.parametrize("variant", [dict(), dict(observation="box", normalize=True), "black_death", "vector"])
def test_a_fresh_env_pickles_and_its_copy_runs_the_same_episodes(variant):
    """SuperSuit's concatenation and Ray copy an env by (cloud)pickling it before its first reset: the
    compiled bundles are left out of the pickle and made again, and the copy gives the same steps."""
    import cloudpickle

    if variant == "vector":
        env = vector_env(3, steps=20, episodes=2, observation="box", normalize=True)
    elif variant == "black_death":
        env = black_death(parallel_env(steps=20, observation="box", normalize=True, **DEPLETING))
    else:
        env = parallel_env(steps=20, episodes=2, **variant)
    twin = cloudpickle.loads(cloudpickle.dumps(env))
    seen = []
    for e in (env, twin):
        g = np.random.default_rng(4)
        obs, _ = e.reset(seed=7)
        trail = [obs]
        for _ in range(25):  # past the first episode's end
            if variant == "vector":
                out = e.step(g.integers(0, 5, (e.num_envs, e.uavs)))
            else:
                out = e.step({a: int(g.integers(0, 5)) for a in e.agents}) if e.agents else None
                if out is None:
                    obs, _ = e.reset()
                    out = (obs,)
            trail.append(out[0])
        seen.append(trail)
    flat = [[_flat(obs) for obs in trail] for trail in seen]
    assert len(flat[0]) == 26 and all(np.array_equal(a, b) for a, b in zip(*flat))


def _flat(x) -> np.ndarray:
    """Observations of any variant (arrays, dicts of agents, dicts of fields) as one float array."""
    if isinstance(x, dict):
        return np.concatenate([_flat(x[k]) for k in sorted(x)] or [np.zeros(0)])
    return np.ravel(np.asarray(x, dtype=float))


def test_black_death_ends_episodes_at_truncation_for_supersuit():
    supersuit = pytest.importorskip("supersuit", reason="SuperSuit is not installed (pip install \"uavsim-spectrum[sb3]\")")
    env = black_death(parallel_env(steps=50, observation="box", normalize=True, **DEPLETING))
    vec = supersuit.concat_vec_envs_v1(supersuit.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0,
                                       base_class="gymnasium")
    vec.reset(seed=1)
    g = np.random.default_rng(0)
    dead = 0
    for t in range(160):  # three episodes and more: each must end and reset (no "no live agent" error)
        obs, rewards, term, trunc, _ = vec.step(g.integers(0, 5, vec.num_envs))
        assert obs.shape == (8, 12) and np.isfinite(obs).all()
        dead += int(term.sum())
    assert dead > 0


def test_the_sb3_view_marks_dones_timeouts_and_terminal_observations():
    pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is not installed (pip install \"uavsim-spectrum[sb3]\")")

    venv = vector_env(3, steps=4, episodes=2, observation="box", normalize=True).sb3()
    assert venv.num_envs == 15 and venv.observation_space.shape == (12,)
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (15, 12)
    for t in range(4):
        obs, rewards, dones, infos = venv.step(np.full(15, 4))
    assert dones.all() and all(i["TimeLimit.truncated"] and i["terminal_observation"].shape == (12,) for i in infos)
    assert obs.shape == (15, 12)


def test_ppo_learns_on_the_sb3_view():
    pytest.importorskip("torch", reason="torch is not installed (pip install \"uavsim-spectrum[sb3]\")")
    pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is not installed (pip install \"uavsim-spectrum[sb3]\")")
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = vector_env(2, steps=20, observation="box", normalize=True).sb3()
    model = PPO("MlpPolicy", venv, seed=0, n_steps=32, batch_size=80, n_epochs=1, device="cpu")
    model.learn(total_timesteps=640)
    assert model.num_timesteps == 640
    actions, _ = model.predict(venv.reset(), deterministic=True)
    assert actions.shape == (10,) and ((0 <= actions) & (actions <= 4)).all()


@pytest.mark.slow
def test_render_returns_the_animation_frame_of_the_slot(tmp_path):
    """render() after the last slot is `uavsim animate`'s frame of that slot (the map; the inset's scale may differ)."""
    schedule = {"runs": 1, "episodes": 1, "steps": 40}
    env = parallel_env(mode=0, render_mode="rgb_array", **schedule)
    env.reset(seed=1)
    first = env.render()
    assert first.shape == (440, 560, 3) and first.dtype == np.uint8
    env.reset()  # the first slot again (nothing happened): the same frame
    assert (env.render() == first).all()
    drive_with_q_learning(env)  # uavsim run --mode 0's moves, from outside
    last = env.render()
    assert (last != first).any()
    r = run_cli("run", "--mode", "0", "--runs", 1, "--episodes", 1, "--steps", 40, "--positions", "--every", 1,
                "--out", tmp_path / "run", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("animate", tmp_path / "run", "--out", tmp_path / "still.png", "--quiet")
    assert r.returncode == 0, r.stderr
    from PIL import Image

    still = np.asarray(Image.open(tmp_path / "still.png").convert("RGB"))
    assert still.shape == last.shape
    # Pixel for pixel: the map, the titles, the legend and the colour bar; all but the inset, whose height is
    # fixed by the whole recording in `animate` and grows with the run in render().
    assert (still[:, :390] == last[:, :390]).all() and (still[:270] == last[:270]).all()
    env.close()


def test_render_modes_are_checked():
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(render_mode="ansi")
    env = parallel_env(steps=5)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def drive_with_policy(env, act, observation, normalize):
    """Every run and episode of ``env`` with the policy ``act`` on the env's own observations."""
    s = env.scenario
    for run in range(s.runs):
        for e in range(s.episodes):
            obs, _ = env.reset()
            while env.agents:
                agents = env.agents
                if observation == "dict":
                    batch = {k: np.stack([obs[a][k] for a in agents]) for k in ("observation", "action_mask")}
                else:
                    batch = np.stack([obs[a] for a in agents])
                actions = act(batch)
                obs, *_ = env.step(dict(zip(agents, actions.tolist())))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["linear", "linear-box"])
def test_a_policy_object_in_compare_gives_the_episodes_of_the_env(name, tmp_path):
    schedule = {"runs": 2, "episodes": 2, "steps": 40}
    policy = {p.name: p for p in linear_policy.uavsim_policies()}[name]
    env = parallel_env(mode=6, seed=1, plugins=["linear_policy"], observation=policy.observation,
                       normalize=policy.normalize, **schedule)
    env.reset(seed=1)
    drive_with_policy(env, policy.act, policy.observation, policy.normalize)
    args = []
    for key, value in schedule.items():
        args += [f"--{key}", value]
    r = run_cli("compare", "-p", "linear_policy", "--modes", "6", "--set", f"plugin.plugin-policy.name={name}",
                "--seed", 1, *args, "--out", tmp_path / "cmp", "--quiet")
    assert r.returncode == 0, r.stderr
    text = env.results().csv_text()
    assert text == (tmp_path / "cmp" / "episodes.csv").read_text()
    assert len(text.splitlines()) == 1 + 2 * 2 * 5 and int(np.sum(env.results().column("moves"))) > 0
    manifest = json.loads((tmp_path / "cmp" / "manifest.json").read_text())
    assert "plugin-policy" in json.dumps(manifest)


@pytest.mark.slow
def test_plugin_policy_without_a_registered_policy_is_one_line(tmp_path):
    r = run_cli("compare", "--modes", "0,6", "--runs", 1, "--episodes", 1, "--steps", 5, "--out", tmp_path / "o")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "uavsim: error: <scenario>: plugin.plugin-policy.name: no plugin registered a policy: load one with -p "
        "MODULE (a module whose uavsim_policies hook returns uavsim.Policy objects)"]
    r = run_cli("compare", "-p", "linear_policy", "--modes", "6", "--runs", 1, "--episodes", 1, "--steps", 5,
                "--out", tmp_path / "o2")
    assert r.returncode == 2 and "several policies are registered (linear, linear-box): name one" in r.stderr


WANT = "expected an integer action for each of the 5 UAVs, shape (5,), in 0..4 (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY)"
BAD_POLICIES = {
    "floats": f"act() returned ndarray of float64 (5,); {WANT}",
    "bools": f"act() returned ndarray of bool (5,); {WANT}",
    "wrong-shape": f"act() returned ndarray of int64 (5, 2); {WANT}",
    "none": f"act() returned None; {WANT}",
    "ninety-nine": f"act() returned action 99 for UAV 0 of lane 0; {WANT}",
    "minus-one": f"act() returned action -1 for UAV 4 of lane 0; {WANT}",
    "raises": "act() failed: KeyError: 'weights'",
    "exits": "act() called sys.exit(3); a policy returns actions, it never ends the command",
}


@pytest.mark.parametrize("name", list(BAD_POLICIES))
def test_a_policy_object_that_misbehaves_is_blamed_in_one_line(name, tmp_path):
    """What ``act`` returns is checked as the env checks actions (nothing rounded, nothing outside 0..4); what it
    raises, or a sys.exit in it, stops the command: exit 1, one line naming the policy, never an internal error."""
    from conftest import run_main

    r = run_main("compare", "-p", "bad_policies", "--modes", "0,6", "--set", f"plugin.plugin-policy.name={name}",
                 "--runs", 1, "--episodes", 1, "--steps", 5, "--quiet", "--out", tmp_path / "o")
    assert (r.returncode, r.stderr) == (1, f"uavsim: strategy error: policy {name!r} (from plugin 'bad_policies'): "
                                           f"{BAD_POLICIES[name]}\n")
    assert json.loads((tmp_path / "o" / "manifest.json").read_text())["complete"] is False


def test_a_policy_object_may_return_a_list_of_integers(tmp_path):
    from conftest import run_main

    r = run_main("compare", "-p", "bad_policies", "--modes", "0,6", "--set", "plugin.plugin-policy.name=a-list",
                 "--runs", 1, "--episodes", 1, "--steps", 5, "--quiet", "--out", tmp_path / "ok")
    assert (r.returncode, r.stderr) == (0, "")


@pytest.mark.parametrize("case", ["float-actions", "bool-actions", "dict-actions", "none-actions", "float-seed",
                                  "negative-seed", "seed-list-float", "options-list", "run-negative", "run-float",
                                  "num-envs-zero", "num-envs-float", "sets-5"])
def test_the_vector_env_refuses_what_parallel_env_refuses(case):
    """The vector env's checks are parallel_env's: nothing rounded, one typed error with its argument."""
    from uavsim import InvalidAction, UsageError

    calls = {
        "float-actions": (lambda v: v.step(np.full((2, 5), 2.0)), InvalidAction, "dtype float64"),
        "bool-actions": (lambda v: v.step(np.ones((2, 5), dtype=bool)), InvalidAction, "dtype bool"),
        "dict-actions": (lambda v: v.step({"uav_0": 4}), InvalidAction, "integer array"),
        "none-actions": (lambda v: v.step(None), InvalidAction, "integer array"),
        "float-seed": (lambda v: v.reset(seed=1.5), UsageError, "reset: seed must be an integer"),
        "negative-seed": (lambda v: v.reset(seed=-1), UsageError, "reset: seed must be 0.."),
        "seed-list-float": (lambda v: v.reset(seed=[1, 1.5]), UsageError, "reset: seed must be an integer"),
        "options-list": (lambda v: v.reset(options=[("run", 1)]), UsageError, "options must be a dict"),
        "run-negative": (lambda v: v.reset(options={"run": -1}), UsageError, r"options\['run'\] must be >= 0"),
        "run-float": (lambda v: v.reset(options={"run": 1.5}), UsageError, r"options\['run'\] must be an integer"),
        "num-envs-zero": (lambda v: vector_env(0, steps=3), UsageError, "num_envs must be >= 1"),
        "num-envs-float": (lambda v: vector_env(2.0, steps=3), UsageError, "num_envs must be an integer"),
        "sets-5": (lambda v: vector_env(2, steps=3, sets=5), UsageError, "sets must be a dict"),
    }
    venv = vector_env(2, steps=3, episodes=1)
    venv.reset(seed=1)
    call, kind, message = calls[case]
    with pytest.raises(kind, match=message):
        call(venv)
    obs, rewards, *_ = venv.step(np.full((2, 5), 4))  # still usable: nothing was played or changed
    assert rewards.shape == (2, 5)


def test_black_death_refuses_an_unknown_agent_and_drops_only_gone_ones():
    from uavsim import InvalidAction

    env = black_death(parallel_env(steps=3))
    env.reset(seed=1)
    with pytest.raises(InvalidAction, match="unknown agent 'uav_99'"):
        env.step({"uav_99": 4})
    with pytest.raises(InvalidAction, match="not an integer"):
        env.step({a: 2.5 for a in env.possible_agents})
    obs, rewards, *_ = env.step({a: 4 for a in env.possible_agents})
    assert set(rewards) == set(env.possible_agents)
