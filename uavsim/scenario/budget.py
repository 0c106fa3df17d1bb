"""The resource budget of a command, estimated from the scenario before anything runs.

The estimate counts the arrays that grow with the scenario (per lane = per run
simulated together; a unit is the runs of one ``--batch``):

* Q-tables ``lanes x UAVs x states x 5`` doubles (a tabular agent is assumed
  for every mobility strategy: an upper bound for the others);
* rate maps ``lanes x UAVs x states`` doubles, and the slot stacks;
* the per-episode uniform draws of the mobility agent ``lanes x steps x UAVs``;
* in dynamic scenarios the per-slot timeline ``episodes x steps x lanes``,
  kept again per run in the results;
* the emergency centre's allocation, ``k = min(UAVs, regions)``: ``bipartite``
  (modes 0, 3, 4, 5) works on candidate pairs, about 40 per UAV at about 100
  bytes each; a strategy named in ``strategies.sensing_allocation`` other than
  ``bipartite`` or ``random`` is taken to read the ``k x k`` matrices (about 40
  bytes per entry; ``preference`` holds more, as Python lists);
* the result rows ``modes x runs x episodes x UAVs`` (about 600 bytes each as
  Python tuples) and, with ``--trace``, nothing more in memory (it streams).

``--jobs J`` runs up to J units at once. The output size is the CSV rows (about
120 bytes each), the trace (about 90 bytes per UAV per slot) and the timeline.
"""

from __future__ import annotations

import os

from uavsim.plugin.params import ScenarioError

ROW_BYTES = 600  # one episodes.csv row held as a Python tuple
CSV_ROW_BYTES = 120
TRACE_ROW_BYTES = 90
ALLOCATION_ENTRY_BYTES = 40  # per entry of the k x k allocation matrices (measured: about 31)
CANDIDATE_BYTES_PER_UAV = 4000  # bipartite's candidate pairs and their arrays, per sensing UAV
SPARSE_ALLOCATIONS = (None, "bipartite", "random")  # strategies that never build k x k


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


def estimate(s: dict, modes: int = 1, jobs: int = 1, batch: int | None = None, trace: bool = False) -> dict:
    """Bytes of memory and of output that the command will need, with the largest parts named."""
    (l1, l2), (mx, my) = s["world"]["grid"], s["world"]["regions"]
    states = (l1 // mx) * (l2 // my)
    uavs = s["uav"]["count"] + sum(1 for ev in s["events"] if ev.get("kind") == "uav_join")
    runs, episodes, steps = s["runs"], s["episodes"], s["steps"]
    lanes = min(runs, batch or runs)
    k_alloc = min(uavs, mx * my)
    dynamic = bool(s["events"]) or s["disaster"]["model"] is not None or s["dynamics"]["check_every"] > 0
    per_unit = {
        "Q-tables (lanes x UAVs x states x 5)": lanes * uavs * states * 5 * 8,
        "rate maps (lanes x UAVs x states)": lanes * uavs * states * 8 * 2,
        "per-slot draws (lanes x steps x UAVs)": lanes * steps * uavs * 8,
        "slot stacks (lanes x UAVs)": lanes * uavs * 8 * 40,
        "timeline (episodes x steps x lanes)": (episodes * steps * lanes * 8 * 2) if dynamic else 0,
        "regions (M)": mx * my * 8 * 16,
        # The EC's allocation: bipartite's candidate pairs, or the k x k matrices of a strategy that reads them.
        # (Small fleets: bipartite's dense solve, k^2 entries below the candidate pairs' cost.)
        "allocation (candidate pairs, or k x k)": (
            min(k_alloc ** 2 * ALLOCATION_ENTRY_BYTES, k_alloc * CANDIDATE_BYTES_PER_UAV)
            if s["strategies"].get("sensing_allocation") in SPARSE_ALLOCATIONS
            else k_alloc ** 2 * ALLOCATION_ENTRY_BYTES),
    }
    together = max(1, min(jobs, modes * -(-runs // lanes)))
    parts = {k: v * together for k, v in per_unit.items()}
    rows = modes * runs * episodes * uavs
    parts["result rows (modes x runs x episodes x UAVs)"] = rows * ROW_BYTES
    if dynamic:
        parts["timelines of all runs"] = modes * runs * episodes * steps * 8
    memory = sum(parts.values())
    output = rows * CSV_ROW_BYTES + (modes * runs * episodes * steps * uavs * TRACE_ROW_BYTES if trace else 0) \
        + (modes * runs * episodes * steps * 8 if dynamic else 0)
    return {"memory": memory, "output": output, "parts": parts}


def check(s: dict, source: str, limit: int, modes: int = 1, jobs: int = 1, batch: int | None = None,
          trace: bool = False) -> dict:
    """Refuse a command whose estimated memory exceeds ``limit`` bytes, naming the estimate and its largest part."""
    est = estimate(s, modes, jobs, batch, trace)
    if est["memory"] > limit:
        part, size = max(est["parts"].items(), key=lambda kv: kv[1])
        raise ScenarioError(source, "memory", f"needs about {human(est['memory'])} (largest: {part} "
                            f"{human(size)}), more than --max-memory {human(limit)}; lower runs, steps, "
                            "uav.count or the grid, or give --batch")
    return est
