"""The resource budget of a command, estimated from the scenario before anything runs.

One estimate per command, each an upper bound of the peak resident memory of
the process (``ru_maxrss``), compared with ``--max-memory`` (default: 75% of
the machine's RAM) before any folder is made:

* :func:`estimate` / :func:`check`: ``run`` and ``compare`` (``--positions``,
  ``--trace``, ``--jobs`` and ``--batch`` included), ``validate`` and every
  sweep point;
* :func:`check_render`: an env made with ``render_mode``;
* :func:`check_animate`: ``uavsim animate``;
* :func:`check_vector`: ``vector_env(num_envs)``;
* :func:`check_plot_rows`: ``uavsim plot`` (a row budget: reading is the cost).

What a run counts (per lane = per run simulated together; a unit is the runs
of one ``--batch``; ``--jobs J`` runs up to J units at once):

* the process itself (the interpreter, numpy, SciPy, numba's compiled
  kernels, matplotlib drawing the figures), whatever the scenario;
* Q-tables ``lanes x UAVs x states x 5`` doubles (a tabular agent is assumed
  for every mobility strategy: an upper bound for the others), the rate maps
  ``lanes x UAVs x states`` and their memo (up to 64 allocations' maps), the
  temporaries of one rate-map pass, the slot stacks;
* the per-episode uniform draws of the mobility agent ``lanes x steps x UAVs``;
* what grows with the regions ``M``: the region arrays, priorities and the
  allocation's per-region arrays (shared by the lanes), and each lane's
  priorities (more of them in dynamic scenarios);
* a disaster model's grid: a cell state per lane and one step's temporaries;
* in dynamic scenarios the per-slot timeline ``episodes x steps x lanes``,
  kept again per run in the results;
* the emergency centre's allocation, ``k = min(UAVs, regions)``: ``bipartite``
  (modes 0, 3, 4, 5) works on candidate pairs, about 40 per UAV at about 100
  bytes each; a strategy named in ``strategies.sensing_allocation`` other than
  ``bipartite`` or ``random`` is taken to read the ``k x k`` matrices (about 40
  bytes per entry; ``preference`` holds more, as Python lists);
* with ``--positions K``: every lane's frames (``episodes x steps / K`` of
  them, each ``8 x UAVs + 4 x M + 48`` bytes and, with a disaster model, a
  byte per cell), and all runs' frames again when they are merged;
* the result rows ``modes x runs x episodes x UAVs`` (about 600 bytes each as
  Python tuples) and, with ``--trace``, nothing more in memory (it streams).

The output size is the CSV rows (about 120 bytes each), the trace (about 90
bytes per UAV per slot), the timeline and ``positions.npz``.

Every coefficient below was measured on a small case, as its comment says:
"tracemalloc" is the peak traced by :mod:`tracemalloc` over the arrays it
counts (``uavsim.api.run_into`` in-process, kernels compiled), ``ru_maxrss``
the peak resident memory of a ``uavsim`` child process (Linux, CPython 3.11,
numpy 2.4, numba 0.68). A plugin's own arrays are not counted.
"""

from __future__ import annotations

import os

from uavsim.plugin.errors import ScenarioError
from uavsim.scenario.schema import Scenario

ROW_BYTES = 600  # one episodes.csv row held as a Python tuple
CSV_ROW_BYTES = 120
TRACE_ROW_BYTES = 90
ALLOCATION_ENTRY_BYTES = 40  # per entry of the k x k allocation matrices (measured: about 31)
CANDIDATE_BYTES_PER_UAV = 4000  # bipartite's candidate pairs and their arrays, per sensing UAV
SPARSE_ALLOCATIONS = (None, "bipartite", "random")  # strategies that never build k x k
#: The process itself: ru_maxrss of the smallest commands (1 run, 1 episode of 5 slots, 9x9 grid, 2 UAVs):
#: run 190 MiB, run --positions or --trace 188, a dynamic run 246, compare (its PNG and PDF figures) 268,
#: compare with a wildfire 270. Taken for every command, with 10% above the largest.
PROCESS_BYTES = 300 << 20
#: Per UAV per state per lane besides the Q-tables: the lane's rate maps and their copies. tracemalloc: a
#: 1000x1000 grid in 4 regions (250,000 states), 3 UAVs, 1 and 4 runs: 41.5 MiB a lane, 58 B per UAV-state,
#: of which 40 are the Q-table.
MAP_BYTES = 24
#: The temporaries of one rate-map pass (points, distances, gains over max(2^16, states) cells). tracemalloc,
#: same case: 45 MiB above the lanes' arrays for 250,000 states, 190 B a cell.
PASS_CELL_BYTES = 190
PASS_CELLS = 1 << 16  # uavsim.physics.ratemap.CHUNK_CELLS
#: The rate maps' memo keeps up to this many allocations' maps (uavsim.engine.channelmaps).
MEMO_ENTRIES = 64
#: Per region, shared by the lanes: region centres and origins, priorities, the allocation's per-region
#: arrays, the first allocation's key. tracemalloc, one-cell regions, 1 run: 27.9 MiB at 90,000 regions,
#: 160 MiB at 10^6 (modes 0 and 4; mode 2: 125), 16.5 MiB at 900: 138-150 B a region.
REGION_BYTES = 160
#: Per region per lane: the lane's priorities (static), and in dynamic scenarios also their baseline, the
#: disaster's priorities and the situation's copies. tracemalloc, 10^6 one-cell regions, 1 against 3 runs:
#: 7.6 MiB a lane (8 B a region); with a wildfire, 1 against 4 runs: 53.5 MiB a lane, of which 8 B a cell is
#: the fire's grid (below): 44 B a region.
REGION_LANE_BYTES, DYNAMIC_REGION_LANE_BYTES = 8, 48
#: A disaster model's grid: the wildfire keeps an int64 age per cell per lane; one step's temporaries (the
#: burning mask, the draws compared, the neighbour shifts) take 12 B a cell more, one lane at a time; its
#: hazard() 8 B a cell (recorded with --positions). tracemalloc of plugins.wildfire.Wildfire on a 2000x2000
#: grid: 8.2, 12.0 and 8.0 B a cell.
DISASTER_CELL_LANE_BYTES, DISASTER_STEP_CELL_BYTES, HAZARD_CELL_BYTES = 8, 12, 8
#: The terrain's shadowing field (uavsim.physics.shadowing): the noise, the smoothed field and the gain while it is
#: made, the gain (8 B a cell) kept. tracemalloc of shadowing_gain on 2000x2000 and 1000x3000 grids: 24.0 B a cell.
SHADOWING_CELL_BYTES = 24
#: A positions frame per lane (uavsim.record.positions): cells 4, role 1, alive 1, flight 2 bytes per UAV;
#: 4 per region; time, nodes and sum_rate 48; one byte per cell with a disaster model (the hazard).
FRAME_UAV_BYTES, FRAME_REGION_BYTES, FRAME_FIXED_BYTES = 8, 4, 48
#: A recorded re-allocation flight: a Python tuple of 7 ints in a list (about 250 B with its ints).
FLIGHT_BYTES = 250
#: The animation's image and the arrays it is drawn from, per grid cell (5x5 pixels of RGBA doubles a cell,
#: the colour lookups, the hazard tiles), and matplotlib's figure. tracemalloc of the first render() of a
#: wildfire env: 120.5 MiB at 200x200, 414.1 MiB at 400x400: 2565 B a cell and 23 MiB.
SCENE_CELL_BYTES, SCENE_FIXED_BYTES = 2600, 24 << 20
#: Rows of episodes.csv that ``uavsim plot`` reads unless --max-rows says otherwise: every cell is parsed and
#: checked in Python, about 23 us a row (a 10^5-row episodes.csv: 2.3 s of CPU in load_results), so 2x10^6
#: rows take about 45 s and 10^7 about 4 minutes.
PLOT_ROWS = 2_000_000
PLOT_ROW_SECONDS = 23e-6


def machine_memory() -> int:
    """Physical memory in bytes."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def default_limit() -> int:
    """75% of the machine's memory."""
    return int(0.75 * machine_memory())


def human(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        if abs(n) < 1024 or unit == "EiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} EiB"


def parse_size(text: str) -> int:
    """``4G``, ``512M``, ``100k`` or plain bytes; ValueError otherwise."""
    t = str(text).strip().upper().removesuffix("B").removesuffix("I")
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}.get(t[-1:], 1)
    number = t[:-1] if scale != 1 else t
    if len(number) > 20:
        raise ValueError(text)
    value = float(number)
    if not value > 0 or value != value or value == float("inf"):
        raise ValueError(text)
    return int(value * scale)


def _shape(s: Scenario) -> dict:
    (l1, l2), (mx, my) = s.world.grid, s.world.regions
    uavs = s.uav.count + sum(1 for ev in s.events if ev.kind == "uav_join")
    dynamic = bool(s.events) or s.disaster.model is not None or s.dynamics.check_every > 0
    return {"cells": l1 * l2, "regions": mx * my, "states": (l1 // mx) * (l2 // my), "uavs": uavs,
            "dynamic": dynamic, "disaster": s.disaster.model is not None}


def _allocations(s: Scenario) -> int:
    """How many allocations a lane makes at most: the first, one per dynamicity check, one per event."""
    checks = s.episodes * s.steps // s.dynamics.check_every if s.dynamics.check_every > 0 else 0
    dynamic = _shape(s)["dynamic"]
    return 1 + checks + (s.episodes if dynamic else 0) + len(s.events)


def frame_bytes(s: Scenario) -> int:
    """Bytes of one positions frame of one lane (uavsim.record.positions)."""
    g = _shape(s)
    return g["uavs"] * FRAME_UAV_BYTES + g["regions"] * FRAME_REGION_BYTES + FRAME_FIXED_BYTES \
        + (g["cells"] if g["disaster"] else 0)


def estimate(s: Scenario, modes: int = 1, jobs: int = 1, batch: int | None = None, trace: bool = False,
             positions: int | None = None) -> dict:
    """Bytes of memory and of output that ``run``/``compare`` of ``s`` will need, with the parts named.

    ``parts`` are the scenario's arrays (see the module doc); ``memory`` is their sum plus
    :data:`PROCESS_BYTES`, the process itself. ``positions`` is ``K`` of ``--positions --every K``.
    """
    g = _shape(s)
    uavs, states, regions, cells, dynamic = g["uavs"], g["states"], g["regions"], g["cells"], g["dynamic"]
    runs, episodes, steps = s.runs, s.episodes, s.steps
    lanes = min(runs, batch or runs)
    k_alloc = min(uavs, regions)
    # Lanes of one allocation share one memo entry; every re-allocation may add one.
    memo = min(MEMO_ENTRIES, lanes * (_allocations(s) if dynamic else 1))
    per_unit = {
        "Q-tables (lanes x UAVs x states x 5)": lanes * uavs * states * 5 * 8,
        "rate maps (lanes x UAVs x states)": lanes * uavs * states * MAP_BYTES,
        "rate-map memo (allocations x UAVs x states)": memo * (uavs + 2) * states * 8,
        "rate-map pass (states)": max(PASS_CELLS, states) * PASS_CELL_BYTES,
        "per-slot draws (lanes x steps x UAVs)": lanes * steps * uavs * 8,
        "slot stacks (lanes x UAVs)": lanes * uavs * 8 * 40,
        "timeline (episodes x steps x lanes)": (episodes * steps * lanes * 8 * 2) if dynamic else 0,
        "regions (M, and lanes x M)": regions * REGION_BYTES
        + lanes * regions * (DYNAMIC_REGION_LANE_BYTES if dynamic else REGION_LANE_BYTES),
        "disaster grid (lanes x cells)": (lanes * cells * DISASTER_CELL_LANE_BYTES + cells * DISASTER_STEP_CELL_BYTES)
        if g["disaster"] else 0,
        "shadowing field (cells)": cells * SHADOWING_CELL_BYTES if s.radio.shadowing_db > 0 else 0,
        # The EC's allocation: bipartite's candidate pairs, or the k x k matrices of a strategy that reads them.
        # (Small fleets: bipartite's dense solve, k^2 entries below the candidate pairs' cost.)
        "allocation (candidate pairs, or k x k)": (
            min(k_alloc ** 2 * ALLOCATION_ENTRY_BYTES, k_alloc * CANDIDATE_BYTES_PER_UAV)
            if s.strategies.sensing_allocation in SPARSE_ALLOCATIONS
            else k_alloc ** 2 * ALLOCATION_ENTRY_BYTES),
    }
    frames = episodes * steps // positions if positions else 0
    if positions:
        per_unit["positions frames (lanes x episodes x steps / K)"] = lanes * frames * frame_bytes(s) \
            + lanes * _allocations(s) * uavs * FLIGHT_BYTES + (cells * HAZARD_CELL_BYTES if g["disaster"] else 0)
    together = max(1, min(jobs, modes * -(-runs // lanes)))
    parts = {k: v * together for k, v in per_unit.items()}
    rows = modes * runs * episodes * uavs
    parts["result rows (modes x runs x episodes x UAVs)"] = rows * ROW_BYTES
    if dynamic:
        parts["timelines of all runs"] = modes * runs * episodes * steps * 8
    record = runs * frames * frame_bytes(s) if positions else 0
    if positions:  # every run's frames read back and written as one positions.npz
        parts["positions.npz (runs x episodes x steps / K)"] = record
    memory = PROCESS_BYTES + sum(parts.values())
    output = rows * CSV_ROW_BYTES + (modes * runs * episodes * steps * uavs * TRACE_ROW_BYTES if trace else 0) \
        + (modes * runs * episodes * steps * 8 if dynamic else 0) + record
    return {"memory": memory, "output": output, "parts": parts}


#: What to lower for each part of :func:`estimate`, as the refusal says it.
LOWER = {
    "Q-tables": "lower uav.count or world.grid, raise world.regions, or give --batch",
    "rate maps": "lower uav.count or world.grid, raise world.regions, or give --batch",
    "rate-map memo": "lower uav.count or world.grid, raise world.regions or dynamics.check_every, or give --batch",
    "rate-map pass": "lower world.grid or raise world.regions",
    "per-slot draws": "lower steps or uav.count, or give --batch",
    "slot stacks": "lower uav.count, or give --batch",
    "timeline": "lower episodes or steps, or give --batch",
    "regions": "lower world.regions, or give --batch",
    "disaster grid": "lower world.grid, or give --batch",
    "shadowing field": "lower world.grid, or set radio.shadowing_db = 0",
    "allocation": "lower uav.count or world.regions (bipartite works on candidate pairs, not k x k)",
    "positions frames": "record fewer frames (raise --every K, lower episodes or steps), or give --batch",
    "positions.npz": "record fewer frames (raise --every K, lower runs, episodes or steps)",
    "result rows": "lower runs, episodes or uav.count",
    "timelines of all runs": "lower runs, episodes or steps",
}


def _refuse(source: str, key: str, est: dict, limit: int, limit_name: str, lower: str | None = None):
    part, size = max(est["parts"].items(), key=lambda kv: kv[1])
    hint = lower or next(v for k, v in LOWER.items() if part.startswith(k))
    if limit < PROCESS_BYTES + PASS_CELLS * PASS_CELL_BYTES:  # below the least any run needs: nothing to lower
        hint = f"uavsim itself takes about {human(PROCESS_BYTES)}: give {limit_name} {human(est['memory'])} or more"
    raise ScenarioError(source, key, f"needs about {human(est['memory'])} (largest: {part} {human(size)}; "
                        f"the process itself {human(PROCESS_BYTES)}), more than {limit_name} {human(limit)}; {hint}")


def check(s: Scenario, source: str, limit: int, modes: int = 1, jobs: int = 1, batch: int | None = None,
          trace: bool = False, positions: int | None = None) -> dict:
    """Refuse a command whose estimated memory exceeds ``limit`` bytes, naming the estimate, its largest part
    and what to lower."""
    est = estimate(s, modes, jobs, batch, trace, positions)
    if est["memory"] > limit:
        _refuse(source, "memory", est, limit, "--max-memory")
    return est


def scene_bytes(s: Scenario) -> int:
    """The animation's figure of ``s``'s grid (:class:`uavsim.viz.animate.Scene`): its image and its sources."""
    return _shape(s)["cells"] * SCENE_CELL_BYTES + SCENE_FIXED_BYTES


def _env_run(s: Scenario, lanes: int) -> dict:
    """An env's run of ``lanes`` lanes: :func:`estimate` without the results, which grow with the episodes the
    env is stepped through (an env's scenario may plan 10^6 episodes and be stepped through a few)."""
    est = estimate(s.replace(runs=lanes))
    for part in ("result rows (modes x runs x episodes x UAVs)", "timelines of all runs"):
        est["parts"].pop(part, None)
    est["memory"] = PROCESS_BYTES + sum(est["parts"].values())
    return est


def check_render(s: Scenario, source: str, limit: int | None = None) -> dict:
    """An env's ``render_mode``: the env's run (one lane), its record of a frame every slot (allocated for the
    whole run) and the figure.

    Refused as a :class:`ScenarioError` (key ``render_mode``) above ``limit`` (default: 75% of the RAM)."""
    limit = default_limit() if limit is None else limit
    est = _env_run(s, 1)
    est["parts"]["positions frames (episodes x steps)"] = s.episodes * s.steps * frame_bytes(s)
    est["parts"]["the figure (grid cells)"] = scene_bytes(s)
    est["memory"] = PROCESS_BYTES + sum(est["parts"].values())
    if est["memory"] > limit:
        _refuse(source, "render_mode", est, limit, "75% of this machine's memory" if limit == default_limit()
                else "the limit", "lower world.grid, episodes or steps, or render no frames (render_mode=None)")
    return est


def check_animate(s: Scenario, source: str, every: int, limit: int | None = None) -> dict:
    """``uavsim animate`` of a run of ``s`` recorded every ``every`` slots: the run's record and the figure.

    Refused as a :class:`ScenarioError` (key ``memory``) above ``limit`` (default: 75% of the RAM)."""
    limit = default_limit() if limit is None else limit
    parts = {"the run's record (episodes x steps / K frames)": s.episodes * s.steps // every * frame_bytes(s),
             "the figure (grid cells)": scene_bytes(s)}
    est = {"memory": PROCESS_BYTES + sum(parts.values()), "parts": parts}
    if est["memory"] > limit:
        _refuse(source, "memory", est, limit, "--max-memory", "its grid is too large to draw here: record a "
                "smaller world.grid, or raise --max-memory on a machine with more memory")
    return est


def check_vector(s: Scenario, source: str, num_envs: int, limit: int | None = None) -> dict:
    """``vector_env(num_envs)``: ``num_envs`` runs of ``s`` as lanes of one batch (:func:`_env_run`).

    Refused as a :class:`ScenarioError` (key ``num_envs``) above ``limit`` (default: 75% of the RAM)."""
    limit = default_limit() if limit is None else limit
    est = _env_run(s, num_envs)
    if est["memory"] > limit:
        per_lane = (est["memory"] - PROCESS_BYTES) / num_envs  # nearly every part grows with the lanes
        fits = max(0, int((limit - PROCESS_BYTES) // per_lane))
        _refuse(source, "num_envs", est, limit, "75% of this machine's memory" if limit == default_limit()
                else "the limit", f"lower num_envs ({num_envs}; about {fits} fit), steps or uavs")
    return est


def check_plot_rows(source: str, rows: int, max_rows: int, timeline: bool = False) -> None:
    """``uavsim plot``: refuse to read more than ``max_rows`` rows of episodes.csv (every cell is parsed and
    checked in Python, :data:`PLOT_ROW_SECONDS` a row); ``timeline``: the folder has a timeline figure,
    which does not read them."""
    if rows > max_rows:
        other = "draw only the timeline with --metrics timeline, or " if timeline else ""
        seconds = rows * PLOT_ROW_SECONDS
        took = f"{seconds:.3g} s" if seconds < 120 else f"{seconds / 60:.0f} min"
        raise ScenarioError(source, "rows", f"manifest.json announces {rows} rows, more than the {max_rows} "
                            f"`uavsim plot` reads (about {took} of reading and checking); {other}raise --max-rows")
