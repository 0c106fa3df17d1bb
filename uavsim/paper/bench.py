"""``uavsim bench``: the paper's Table timed on this machine, plus scaling checks.

Every column runs mode 0 with 5 UAVs, 20 runs x 40 episodes (``--quick``:
2 x 4), all runs of a column as lanes of one SimPy loop, in this one process
(``--jobs J``: J processes share the work; see :func:`run_table`).
The one-time compilation of the slot kernels (cached on disk by numba) is
timed apart as ``compile_s``.
"""

from __future__ import annotations

import resource
import time

from uavsim.api import simulate

#: The paper's Table (docs/model.md#runs): grid side, regions, steps, the paper's seconds per episode.
TABLE = [
    (9, 9, 75, 0.16955), (16, 16, 125, 0.27642), (27, 9, 600, 1.30856), (32, 64, 125, 0.25871),
    (32, 16, 500, 1.08395), (64, 256, 125, 0.25251), (64, 64, 500, 1.09411), (64, 16, 2000, 4.28103),
    (81, 81, 600, 1.28783), (81, 9, 6000, 13.04665),
]
UAVS = 5


def column_scenario(grid: int, regions: int, steps: int, runs: int, episodes: int, uavs: int = UAVS) -> dict:
    return {"name": f"table-grid{grid}-regions{regions}", "mode": 0, "runs": runs, "episodes": episodes,
            "steps": steps, "world": {"grid": grid, "regions": regions}, "uav": {"count": uavs}}


def _timed(scenario: dict, jobs: int = 1) -> float:
    t0 = time.perf_counter()
    simulate(scenario, jobs=jobs)
    return time.perf_counter() - t0


def host_reference() -> float:
    """Seconds for a fixed pure-Python loop (best of 3): how fast the host is at the moment of the run.

    This machine's speed varies with the load on its host; the reference puts
    a run's timings in context (it is about 0.03 s on a quiet host).
    """
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        total = 0
        for k in range(1_000_000):
            total += k
        best = min(best, time.perf_counter() - t0)
    return best


def compile_kernels() -> float:
    """Compile (or load from numba's disk cache) every slot kernel; return the seconds it took."""
    t0 = time.perf_counter()
    for mode in (0, 4):  # q-learning and random walk
        simulate({**column_scenario(9, 9, 3, 1, 1), "mode": mode})
    return time.perf_counter() - t0


def peak_rss_mb() -> float:
    """Peak resident memory of this process plus the largest of its finished workers, in MB."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return (own + workers) / 1024.0  # Linux reports KiB


def _column(i: int, wall: float, runs: int, episodes: int) -> dict:
    grid, regions, steps, paper = TABLE[i - 1]
    per_episode = wall / (runs * episodes)
    return {
        "column": i, "grid": grid, "regions": regions, "steps": steps, "runs": runs, "episodes": episodes,
        "wall_s": wall, "s_per_episode": per_episode, "paper_s_per_episode": paper,
        "speedup": paper / per_episode,
        "ns_per_uav_step": wall / (runs * episodes * steps * UAVS) * 1e9,
    }


def _timed_runs(job) -> float:
    """In a worker: simulate some runs of one column, return the seconds it took."""
    grid, regions, steps, runs, episodes, only = job
    t0 = time.perf_counter()
    simulate(column_scenario(grid, regions, steps, runs, episodes), only_runs=only)
    return time.perf_counter() - t0


def run_table(quick: bool = False, progress=None, jobs: int = 1) -> list[dict]:
    """Time every column; with ``jobs > 1`` the work is shared by that many processes.

    In parallel, the costliest column (81x81, 9 regions) comes first with its
    runs split over the processes (its wall time is that of the slowest part),
    then the other columns run whole, side by side, each timed in its process.
    """
    runs, episodes = (2, 4) if quick else (20, 40)
    if jobs <= 1:
        out = []
        for i, (grid, regions, steps, _) in enumerate(TABLE, 1):
            out.append(_column(i, _timed(column_scenario(grid, regions, steps, runs, episodes)), runs, episodes))
            if progress:
                progress(out[-1])
        return out
    import multiprocessing as mp

    from uavsim.api import worker_init

    cost = [steps for _, _, steps, _ in TABLE]  # a slot costs about the same in every column
    big = max(range(len(TABLE)), key=lambda k: cost[k])
    walls: dict[int, float] = {}
    with mp.get_context("fork").Pool(jobs, initializer=worker_init) as pool:
        g, m, steps, _ = TABLE[big]
        parts = [tuple(range(runs))[k::jobs] for k in range(jobs)]
        t0 = time.perf_counter()
        pool.map(_timed_runs, [(g, m, steps, runs, episodes, part) for part in parts if part], chunksize=1)
        walls[big] = time.perf_counter() - t0
        rest = sorted((k for k in range(len(TABLE)) if k != big), key=lambda k: -cost[k])
        jobs_rest = [(*TABLE[k][:3], runs, episodes, None) for k in rest]
        for k, wall in zip(rest, pool.map(_timed_runs, jobs_rest, chunksize=1)):
            walls[k] = wall
    out = [_column(k + 1, walls[k], runs, episodes) for k in range(len(TABLE))]
    if progress:
        for col in out:
            progress(col)
    return out


def scaling() -> dict:
    """Cost against 10x the steps, runs and UAVs (81x81 grid, 81 regions, 2 runs x 2 episodes x 3000 steps)."""
    base = column_scenario(81, 81, 3000, 2, 2)
    t = min(_timed(base), _timed(base))  # the first pass also warms caches
    return {
        "base_s": t,
        "steps_x10": _timed({**base, "steps": 10 * base["steps"]}) / t,
        "runs_x10": _timed({**base, "runs": 10 * base["runs"]}) / t,
        "uavs_x10": _timed({**base, "uav": {"count": 10 * UAVS}}) / t,
    }


def bench(quick: bool = False, progress=None, with_scaling: bool = True, jobs: int = 1) -> dict:
    compile_s = compile_kernels()  # before any fork: workers inherit the loaded kernels
    reference = host_reference()
    t0 = time.perf_counter()
    columns = run_table(quick, progress, jobs)
    total = time.perf_counter() - t0
    result = {"quick": quick, "jobs": jobs, "compile_s": compile_s, "total_s": total, "columns": columns,
              "host_reference_s": (reference + host_reference()) / 2}
    result["paper_total_s"] = sum(c["paper_s_per_episode"] for c in columns) * 20 * 40
    result["peak_rss_mb"] = peak_rss_mb()
    if with_scaling:
        result["scaling"] = scaling()
    return result


def format_table(result: dict) -> str:
    head = ("col", "grid", "regions", "steps", "s/episode", "paper s/ep", "speed-up", "ns/UAV-step")
    lines = ["  ".join(f"{h:>11}" for h in head)]
    for c in result["columns"]:
        lines.append("  ".join(f"{v:>11}" for v in (
            c["column"], f"{c['grid']}x{c['grid']}", c["regions"], c["steps"], f"{c['s_per_episode']:.5f}",
            f"{c['paper_s_per_episode']:.3f}", f"{c['speedup']:.0f}x", f"{c['ns_per_uav_step']:.0f}")))
    c0 = result["columns"][0]
    lines.append("")
    where = "in one process" if result.get("jobs", 1) == 1 else f"shared by {result['jobs']} processes"
    lines.append(f"total: {result['total_s']:.2f} s {where} for {c0['runs']} runs x {c0['episodes']} episodes per column "
                 f"(paper: {result['paper_total_s'] / 3600:.2f} h for 20 x 40); compile/load: "
                 f"{result['compile_s']:.2f} s; peak RSS {result['peak_rss_mb']:.0f} MB")
    lines.append(f"host reference: {result['host_reference_s']:.3f} s for a pure-Python loop of 1M additions "
                 "(before and after the Table; the host's speed varies)")
    if "scaling" in result:
        s = result["scaling"]
        lines.append(f"scaling (81x81, 81 regions): 10x steps {s['steps_x10']:.2f}x time, 10x runs "
                     f"{s['runs_x10']:.2f}x, 10x UAVs {s['uavs_x10']:.2f}x")
    return "\n".join(lines)


#: ``bench --env``: the fleets timed, with a world that holds them (one region per UAV at least).
ENV_FLEETS = {5: {}, 50: {"grid": 80, "regions": 64}}


def env_step_cost(uavs: int, slots: int = 20_000, steps: int = 500) -> dict:
    """Microseconds per ``uavsim.env`` step (one slot) with ``uavs`` UAVs, best of three blocks of ``slots``.

    Mode 0 on the default scenario (``ENV_FLEETS`` enlarges the world for larger fleets); the
    actions are drawn up front, uniformly from 0..4 (those leaving a region are taken as Stay),
    so that only ``env.step`` and the resets between episodes are timed.
    """
    import numpy as np

    from uavsim.env import parallel_env

    env = parallel_env(None, 0, uavs=uavs, steps=steps, episodes=10**6, **ENV_FLEETS.get(uavs, {}))
    draws = np.random.default_rng(0).integers(0, 5, size=(steps, uavs)).tolist()
    plan = [dict(zip(env.possible_agents, row)) for row in draws]
    env.reset(seed=0)
    best = float("inf")
    for block in range(4):  # the first block warms up
        t0 = time.perf_counter()
        done = 0
        while done < slots:
            for actions in plan:
                env.step(actions)
            env.reset()
            done += steps
        if block:
            best = min(best, (time.perf_counter() - t0) / done)
    return {"uavs": uavs, "us_per_step": best * 1e6, "slots": slots, "steps": steps}


#: ``bench --env``: the vector env's lane counts, and how many envs SuperSuit concatenates.
VECTOR_LANES = (1, 16, 64)
SUPERSUIT_ENVS = 4


def vector_step_cost(lanes: int, slots: int = 10_000, steps: int = 500) -> dict:
    """Microseconds per agent-step of :func:`uavsim.vector.vector_env` with ``lanes`` runs of the default
    scenario's 5 UAVs (box, normalised: the SB3 recipe's), best of three blocks of ``slots`` slots."""
    import numpy as np

    from uavsim.env import vector_env

    venv = vector_env(lanes, None, 0, steps=steps, episodes=10**6, observation="box", normalize=True)
    plan = np.random.default_rng(0).integers(0, 5, size=(steps, lanes, venv.uavs))
    venv.reset(seed=0)
    best = float("inf")
    for block in range(4):  # the first block warms up
        t0 = time.perf_counter()
        for t in range(slots):
            venv.step(plan[t % steps])
        if block:
            best = min(best, (time.perf_counter() - t0) / slots)
    return {"lanes": lanes, "uavs": venv.uavs, "us_per_agent_step": best * 1e6 / (lanes * venv.uavs),
            "us_per_step": best * 1e6, "slots": slots}


def make_vec_step_cost(lanes: int, slots: int = 10_000, steps: int = 500) -> dict:
    """The same for ``gymnasium.make_vec("uavsim/SingleUav-v0", num_envs=lanes * 5)``: the vector env's lanes with
    one sub-env per UAV of each run (:class:`uavsim.env.agentvector.AgentVectorEnv`), timed in blocks that
    alternate with blocks of the vector env stepped directly (same lanes, same actions), so that the ratio of
    the two best blocks compares them under the same load."""
    import gymnasium
    import numpy as np

    from uavsim.env import ENV_ID, vector_env

    direct = vector_env(lanes, None, 0, steps=steps, episodes=10**6, observation="box", normalize=True)
    K = lanes * direct.uavs
    envs = gymnasium.make_vec(ENV_ID, num_envs=K, steps=steps, episodes=10**6, observation="box", normalize=True)
    plan = np.random.default_rng(0).integers(0, 5, size=(steps, K))
    grid = plan.reshape(steps, lanes, direct.uavs)
    envs.reset(seed=0)
    direct.reset(seed=0)
    best = {"make_vec": float("inf"), "vector": float("inf")}
    for block in range(4):  # the first block warms up
        for name, env, actions in (("make_vec", envs, plan), ("vector", direct, grid)):
            t0 = time.perf_counter()
            for t in range(slots):
                env.step(actions[t % steps])
            if block:
                best[name] = min(best[name], (time.perf_counter() - t0) / slots)
    return {"lanes": lanes, "uavs": direct.uavs, "us_per_agent_step": best["make_vec"] * 1e6 / K,
            "us_per_step": best["make_vec"] * 1e6, "vector_us_per_agent_step": best["vector"] * 1e6 / K,
            "ratio": best["make_vec"] / best["vector"], "slots": slots, "class": type(envs).__name__}


def supersuit_step_cost(envs: int = SUPERSUIT_ENVS, slots: int = 10_000, steps: int = 500) -> dict | None:
    """The same for SuperSuit's concatenation of ``envs`` single envs (``black_death``, box, normalised), in
    one process; None without SuperSuit."""
    try:
        import supersuit
    except ImportError:
        return None
    import numpy as np

    from uavsim.env import black_death, parallel_env

    env = black_death(parallel_env(None, 0, steps=steps, episodes=10**6, observation="box", normalize=True))
    vec = supersuit.concat_vec_envs_v1(supersuit.pettingzoo_env_to_vec_env_v1(env), envs, num_cpus=0,
                                       base_class="gymnasium")
    plan = np.random.default_rng(0).integers(0, 5, size=(steps, vec.num_envs))
    vec.reset(seed=0)
    best = float("inf")
    for block in range(4):
        t0 = time.perf_counter()
        for t in range(slots):
            vec.step(plan[t % steps])
        if block:
            best = min(best, (time.perf_counter() - t0) / slots)
    vec.close()
    return {"envs": envs, "uavs": len(env.possible_agents), "us_per_agent_step": best * 1e6 / vec.num_envs,
            "us_per_step": best * 1e6, "slots": slots, "supersuit": supersuit.__version__}


def env_bench(fleets=tuple(ENV_FLEETS), quick: bool = False) -> dict:
    """The single env (5 and 50 UAVs), the vector env at :data:`VECTOR_LANES` and SuperSuit, timed back to
    back between two host references."""
    reference = host_reference()
    rows = [env_step_cost(n, slots=2_000 if quick else 20_000) for n in fleets]
    for r in rows:
        r["us_per_agent_step"] = r["us_per_step"] / r["uavs"]
    slots = 1_000 if quick else 10_000
    vector = [vector_step_cost(r, slots=slots) for r in VECTOR_LANES]
    make_vec = [make_vec_step_cost(r, slots=slots) for r in VECTOR_LANES]
    concat = supersuit_step_cost(slots=slots)
    return {"env": rows, "vector": vector, "make_vec": make_vec, "supersuit": concat,
            "host_reference_s": (reference + host_reference()) / 2}


def format_env(result: dict) -> str:
    lines = [f"uavsim.env: {r['uavs']:>3} UAVs: {r['us_per_step']:.1f} us per step (one slot; best of 3 x "
             f"{r['slots']} slots, resets included), {r['us_per_agent_step']:.2f} us per agent-step"
             for r in result["env"]]
    for r in result.get("vector", []):
        lines.append(f"uavsim.vector: {r['lanes']:>3} runs x {r['uavs']} UAVs: {r['us_per_agent_step']:.2f} us per "
                     f"agent-step ({r['us_per_step']:.1f} us per step; box, normalised; best of 3 x {r['slots']} slots)")
    for r in result.get("make_vec", []):
        lines.append(f"gymnasium.make_vec: {r['lanes']:>3} runs x {r['uavs']} UAVs = {r['lanes'] * r['uavs']} sub-envs "
                     f"({r['class']}): {r['us_per_agent_step']:.2f} us per agent-step, {r['ratio']:.2f}x the vector "
                     f"env's {r['vector_us_per_agent_step']:.2f} in alternating blocks")
    s = result.get("supersuit")
    if s is not None:
        lines.append(f"SuperSuit {s['supersuit']}: concat_vec_envs_v1 of {s['envs']} envs x {s['uavs']} UAVs: "
                     f"{s['us_per_agent_step']:.2f} us per agent-step ({s['us_per_step']:.1f} us per step)")
    elif "supersuit" in result:
        from uavsim.extras import install_hint

        lines.append(f"SuperSuit: not installed ({install_hint('sb3')}): not timed")
    lines.append(f"host reference: {result['host_reference_s']:.3f} s for a pure-Python loop of 1M additions "
                 "(before and after; the host's speed varies)")
    return "\n".join(lines)
