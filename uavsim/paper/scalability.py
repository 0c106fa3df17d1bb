"""``uavsim reproduce``, section "Scalability: independent learners against one centralised learner".

The paper argues that its independent learners (``q-learning``: one table of
``S x 5`` per UAV) scale where team Q-learning (``team-q-learning``: one
table of ``S**N x 5**N`` for the fleet) does not, and that adding or removing
UAVs does not impact the other UAVs. It measures neither; this module does:

* **cost**: for 2-5 UAVs in regions of 3x3 and 4x4 cells, both learners'
  state counts, Q-table bytes, seconds per episode, and the episodes until
  the greedy policy brings every UAV to its best cell (a greedy walk of the
  *joint* policy from the start cells, :func:`joint_walk`, against the
  brute-force argmax of each UAV's rate map);
* **fleet changes**: a sensing UAV fails, or a UAV joins, at the start of the
  middle episode. The other UAVs' throughput before and after, and after
  against the same runs without the change (the event moved to the mission's
  last slot, so that both runs have the same UAV columns).

Fading is off in this section (``radio.fading = "none"``): each UAV's best
cell is then the same in every episode, and a greedy policy either reaches
it or not.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np

from uavsim.api import open_session, simulate
from uavsim.plugin.hookspec import hookimpl
from uavsim.physics.topology import STAY
from uavsim.scenario.schema import deep_update

LEARNERS = ("q-learning", "team-q-learning")
#: Region shape -> the world that has it (9 regions: room for 5 UAVs and a join).
WORLDS = {(3, 3): {"grid": 9, "regions": 9}, (4, 4): {"grid": 12, "regions": 9}}
FLEETS = (2, 3, 4, 5)
#: scale -> (runs, episodes, steps) of every simulation of the section.
SCHEDULES = {"quick": (3, 16, 120), "paper": (5, 40, 300)}  # paper: 5 runs keep the 4-UAV 4x4 team tables at 1.6 GB
TIE_RTOL = 1e-12
ACTIONS = 5
TEAM_CAP_MB = 1024  # team-q-learning's default plugin.team-q-learning.max_table_mb
#: A shift of the other UAVs' throughput below this share of their best-cell bound is no impact in practice.
NEGLIGIBLE = 0.005

QUOTES = {
    "complexity": "Compared to the methods such as team Q-learning which require one single learner with a huge "
                  "Q-table and state-action values, this method that employs multi learners with no correlation "
                  "has much better time complexity.",
    "experience": "it takes a considerable amount of time for the learner to get experience in large grids. "
                  "Therefore, this centralized model is not scalable",
    "independent": "The model is scalable in the sense that adding or removing the UAVs does not impact the "
                   "performance of other UAVs as they work independently.",
}


def joint_walk(greedy, next_state, start, limit: int = 100_000):
    """Follow the greedy policy of all UAVs of each lane together from ``start`` ``(lanes, uavs)``.

    A centralised learner's greedy move depends on every UAV's cell, so the
    UAVs move together: a walk *settles* when the greedy joint move is all
    Stay, and ends unsettled when a joint cell repeats (a cycle). Returns
    ``(final cells, settled)``.
    """
    state = np.array(start, dtype=np.int64)
    lanes = state.shape[0]
    settled = np.zeros(lanes, dtype=bool)
    active = np.ones(lanes, dtype=bool)
    seen = [{tuple(row)} for row in state]
    for _ in range(limit):
        if not active.any():
            break
        action = np.asarray(greedy(state), dtype=np.int64)
        nxt = next_state[state, action]
        for lane in np.flatnonzero(active):
            if (action[lane] == STAY).all():
                settled[lane], active[lane] = True, False
                continue
            key = tuple(nxt[lane])
            if key in seen[lane]:
                active[lane] = False
                continue
            seen[lane].add(key)
            state[lane] = nxt[lane]
    return state, settled


class GreedyCheck:
    """Observer: per run and episode, does the joint greedy walk put every UAV on its best cell?
    And each UAV's throughput as a share of its best-cell bound ``T * max_s map_i(s)``."""

    def __init__(self) -> None:
        self.reached: dict[tuple[int, int], bool] = {}
        self.share: dict[tuple[int, int], np.ndarray] = {}
        self.seconds: dict[tuple[int, int], float] = {}  # the episode's wall time / the lanes that ran it
        self.t0 = 0.0

    @hookimpl
    def uavsim_episode_start(self, batch, episode):
        self.t0 = time.perf_counter()

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        wall = (time.perf_counter() - self.t0) / batch.lanes
        final, settled = joint_walk(batch.greedy, batch.next_state, batch.start_state)
        maps = batch.maps
        li, ui = np.indices(final.shape)
        best = maps.max(axis=2)
        on_best = (maps[li, ui, final] >= best * (1.0 - TIE_RTOL)).all(axis=1)
        bound = batch.steps * best
        share = np.divide(record.throughput, bound, out=np.zeros_like(bound), where=bound > 0)
        for lane, run in enumerate(batch.runs):
            self.reached[(int(run), int(episode))] = bool(settled[lane] and on_best[lane])
            self.share[(int(run), int(episode))] = share[lane].copy()
            self.seconds[(int(run), int(episode))] = wall

    def raw(self, runs: int, episodes: int) -> list[dict]:
        """Per run and episode: seconds, mean share of the best-cell bound over the UAVs, best cells reached."""
        return [{"run": r, "episode": e, "seconds": self.seconds[(r, e)],
                 "share_best": float(self.share[(r, e)].mean()), "reached_best": self.reached[(r, e)]}
                for r in range(runs) for e in range(episodes)]

    def first_reached(self, runs: int, episodes: int) -> list[int | None]:
        """Per run, the first episode (1-based) after which the greedy policy reaches the best cells."""
        return [next((e + 1 for e in range(episodes) if self.reached[(r, e)]), None) for r in range(runs)]


@dataclass(frozen=True)
class Schedule:
    runs: int
    episodes: int
    steps: int


def base_scenario(shape, uavs: int, learner: str, sc: Schedule) -> dict:
    return {"name": f"scalability-{learner}-{uavs}-{shape[0]}x{shape[1]}", "mode": 0, "runs": sc.runs,
            "episodes": sc.episodes, "steps": sc.steps, "world": dict(WORLDS[shape]), "uav": {"count": uavs},
            "radio": {"fading": "none"}, "strategies": {"mobility": learner}}


def table_bytes(learner: str, cells: int, uavs: int) -> tuple[int, int, int]:
    """``(learners, states per learner, bytes of all tables)`` of one run."""
    if learner == "team-q-learning":
        return 1, cells ** uavs, 8 * cells ** uavs * ACTIONS ** uavs
    return uavs, cells, 8 * uavs * cells * ACTIONS


def observed(scenario: dict) -> tuple[GreedyCheck, float]:
    """Simulate ``scenario`` with the greedy check registered; return it and the wall time."""
    sess = open_session(scenario, source="<reproduce scalability>")
    check = GreedyCheck()
    sess.pm.register(check, name="uavsim.scalability.greedy")
    t0 = time.perf_counter()
    simulate(session=sess)
    return check, time.perf_counter() - t0


def warm_up() -> None:
    """Load (or compile once) every kernel both learners use, so that no timing below includes it."""
    for learner in LEARNERS:
        observed(base_scenario((3, 3), 2, learner, Schedule(1, 2, 3)))


def cost_rows(sc: Schedule) -> list[dict]:
    rows = []
    for shape in WORLDS:
        cells = shape[0] * shape[1]
        for uavs in FLEETS:
            for learner in LEARNERS:
                learners, states, size = table_bytes(learner, cells, uavs)
                row = {"region": f"{shape[0]}x{shape[1]}", "uavs": uavs, "learner": learner, "learners": learners,
                       "states": states, "q_table_bytes": size, "refused": size > TEAM_CAP_MB * 2**20}
                row["raw"] = []
                if not row["refused"]:
                    check, _ = observed(base_scenario(shape, uavs, learner, sc))
                    row["raw"] = check.raw(sc.runs, sc.episodes)
                    row.update(derived(row["raw"], sc))
                rows.append(row)
    return rows


def derived(raw: list[dict], sc: Schedule) -> dict:
    """What the section reports of a learner and fleet, from its per-run, per-episode rows (scalability.csv)."""
    reached = {(x["run"], x["episode"]): x["reached_best"] for x in raw}
    first = [next((e + 1 for e in range(sc.episodes) if reached[(r, e)]), None) for r in range(sc.runs)]
    return {"s_per_episode": float(np.mean([x["seconds"] for x in raw])), "first_reached": first,
            "reached_by_end": sum(reached[(r, sc.episodes - 1)] for r in range(sc.runs))}


def sensing_uav(shape, uavs: int, sets: dict | None = None) -> int:
    """The highest-numbered UAV that senses (not the relay) under the first allocation (``sets`` as
    :func:`fleet_change_rows`)."""
    from uavsim.engine.batch import Batch, build_world
    from uavsim.plugin.registry import choose
    from uavsim.io.results import Results

    sess = open_session(deep_update(base_scenario(shape, uavs, "q-learning", Schedule(1, 1, 1)),
                                    copy.deepcopy(sets or {})))
    s = sess.scenario
    b = Batch(s, build_world(s), choose(sess.registry, s), [0], sess.pm.hook, Results(s, labels=["0"]))
    a = b.allocate()[0]
    return max(u for u in range(uavs) if u != a.relay)


def fleet_change_rows(sc: Schedule, shape=(3, 3), uavs: int = 3, sets: dict | None = None) -> list[dict]:
    """A sensing UAV fails, or a UAV joins, at the start of the middle episode; both learners.

    ``sets``: nested scenario keys over the section's own (a rule set of :mod:`uavsim.paper.profiles`).
    """
    mid = sc.episodes // 2
    at, never = mid * sc.steps, sc.episodes * sc.steps - 1  # the baseline's event: the mission's last slot
    fails = sensing_uav(shape, uavs, sets)
    l1 = WORLDS[shape]["grid"]
    events = {
        "uav_failure": lambda t: [{"kind": "uav_failure", "time": t, "uav": fails}],
        "uav_join": lambda t: [{"kind": "uav_join", "time": t, "cell": [l1 // 2, l1 // 2], "energy": 4500.0}],
    }
    rows = []
    for kind, make in events.items():
        others = [u for u in range(uavs) if not (kind == "uav_failure" and u == fails)]
        for learner in LEARNERS:
            runs = {}
            for label, t in (("event", at), ("baseline", never)):
                s = {**base_scenario(shape, uavs, learner, sc), "events": make(t)}
                if sets:
                    s = deep_update(copy.deepcopy(s), copy.deepcopy(sets))
                runs[label], _ = observed(s)
            raw = [{"event": kind, "learner": learner, "scenario": label, "run": r, "episode": e,
                    "share_others": float(runs[label].share[(r, e)][others].mean())}
                   for label in runs for r in range(sc.runs) for e in range(sc.episodes)]
            share = {label: np.array([[x["share_others"] for x in raw if x["scenario"] == label and x["run"] == r]
                                      for r in range(sc.runs)]) for label in runs}
            before = share["event"][:, :mid].mean(axis=1)
            after = share["event"][:, mid:].mean(axis=1)
            base_after = share["baseline"][:, mid:].mean(axis=1)
            rows.append({"event": kind, "learner": learner, "others": others, "episode": mid + 1,
                         "before": before, "after": after, "baseline_after": base_after,
                         "same_before": bool(np.array_equal(share["event"][:, :mid], share["baseline"][:, :mid])),
                         "raw": raw})
    return rows


COST_COLUMNS = ("learner", "uavs", "region_side", "states", "q_table_bytes", "refused", "run", "episode", "seconds",
                "share_best", "reached_best")
FLEET_COLUMNS = ("event", "learner", "scenario", "run", "episode", "share_others")


def write_csvs(data: dict, out) -> list[str]:
    """The section's raw data: ``scalability.csv`` (per learner, fleet, run and episode; a refused team table is
    one row without runs) and ``scalability_fleet.csv`` (the fleet changes, per run and episode)."""
    import csv

    from uavsim.io.atomic import atomic_write

    def cost(fh):
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COST_COLUMNS)
        for r in data["cost"]:
            head = (r["learner"], r["uavs"], r["region"].split("x")[0], r["states"], r["q_table_bytes"],
                    int(r["refused"]))
            if not r["raw"]:
                w.writerow(head + ("", "", "", "", ""))
            for x in r["raw"]:
                w.writerow(head + (x["run"], x["episode"], repr(x["seconds"]), repr(x["share_best"]),
                                   int(x["reached_best"])))

    def fleet(fh):
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(FLEET_COLUMNS)
        for r in data["fleet"]:
            for x in r["raw"]:
                w.writerow((x["event"], x["learner"], x["scenario"], x["run"], x["episode"], repr(x["share_others"])))

    atomic_write(out / "scalability.csv", cost)
    atomic_write(out / "scalability_fleet.csv", fleet)
    return ["scalability.csv", "scalability_fleet.csv"]


def run(scale: str, stage) -> dict:
    runs, episodes, steps = SCHEDULES[scale]
    sc = Schedule(runs, episodes, steps)
    with stage("scalability: independent learners against one centralised learner"):
        warm_up()
        return {"schedule": sc, "cost": cost_rows(sc), "fleet": fleet_change_rows(sc)}


# ----------------------------------------------------------------------------- the report's section

def _mean_ci(v) -> tuple[float, float]:
    from uavsim.viz.figures import mean_band

    m, h = mean_band(np.asarray(v, dtype=float).reshape(-1, 1))
    return float(m[0]), float(h[0])


def _pct(v) -> str:
    m, h = _mean_ci(v)
    return f"{100 * m:.1f} ± {100 * h:.1f}"


def _bytes(n: int) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:,.1f} {unit}"
    return f"{n} B"


def _episodes(row: dict, sc: Schedule) -> str:
    if row["refused"]:
        return "—"
    got = [e for e in row["first_reached"] if e is not None]
    if not got:
        return f"not within {sc.episodes} (0/{sc.runs} runs)"
    return f"median {int(np.median(got))} ({len(got)}/{sc.runs} runs)"


def _verdicts(data: dict) -> tuple[list[tuple[str, str, str]], dict]:
    sc, cost, fleet = data["schedule"], data["cost"], data["fleet"]
    pairs = []
    for row in cost:
        if row["learner"] == "team-q-learning":
            ind = next(r for r in cost if r["learner"] == "q-learning" and r["region"] == row["region"]
                       and r["uavs"] == row["uavs"])
            pairs.append((ind, row))
    ran = [(i, t) for i, t in pairs if not t["refused"]]
    bigger = all(t["q_table_bytes"] > i["q_table_bytes"] for i, t in pairs if i["uavs"] >= 2)
    slower = [t["s_per_episode"] / i["s_per_episode"] for i, t in ran]
    largest = max(ran, key=lambda p: p[1]["q_table_bytes"])
    largest_ratio = largest[1]["s_per_episode"] / largest[0]["s_per_episode"]
    refused = [f"{t['uavs']} UAVs in {t['region']}" for _, t in pairs if t["refused"]]
    c1 = (f"Table bytes, team / independent: from {pairs[0][1]['q_table_bytes'] / pairs[0][0]['q_table_bytes']:,.0f}× "
          f"(2 UAVs, {pairs[0][0]['region']}) to {max(t['q_table_bytes'] / i['q_table_bytes'] for i, t in pairs):,.0f}×; "
          f"refused over the {TEAM_CAP_MB} MiB cap: {', '.join(refused) or 'none'}. Seconds per episode, team / "
          f"independent: {min(slower):.2f}× to {max(slower):.2f}× (largest table that ran, {largest[1]['uavs']} UAVs "
          f"in {largest[1]['region']}: {largest[1]['s_per_episode'] * 1e3:.1f} ms against "
          f"{largest[0]['s_per_episode'] * 1e3:.1f} ms).")
    v1 = ("agrees" if bigger and largest_ratio > 2.0
          else "partly (the memory grows as claimed, the time per episode less)" if bigger else "disagrees")
    # Experience: episodes until the greedy policy reaches the best cells, where both ran.
    slow_learn = [(i, t) for i, t in ran if _median(t, sc) > _median(i, sc)]
    c2 = ("Episodes until the greedy policy puts every UAV on its best cell (median over runs; ∞ = not within "
          f"{sc.episodes}): " + "; ".join(f"{t['uavs']} UAVs {t['region']}: {_fmt_med(i, sc)} independent, "
                                           f"{_fmt_med(t, sc)} team" for i, t in ran) + ".")
    v2 = "agrees" if len(slow_learn) == len(ran) else "partly" if slow_learn else "disagrees"
    ind = [r for r in fleet if r["learner"] == "q-learning"]
    team = [r for r in fleet if r["learner"] == "team-q-learning"]
    shift = {r["event"] + r["learner"]: _mean_ci(r["after"] - r["baseline_after"]) for r in fleet}
    def affected(r) -> bool:
        # A change counts when it is both outside the 95% interval and of practical size: the EC's
        # re-allocation after a fleet change may move a UAV, which then learns its new region again.
        m, h = shift[r["event"] + r["learner"]]
        return abs(m) > h + 1e-12 and abs(m) >= NEGLIGIBLE

    unaffected = not any(affected(r) for r in ind)
    team_hit = any(affected(r) for r in team)
    c3 = ("The other UAVs' throughput after the change minus the same runs without it (% of their best-cell "
          "bound): " + "; ".join(f"{r['event']}: {100 * shift[r['event'] + r['learner']][0]:+.2f} ± "
                                  f"{100 * shift[r['event'] + r['learner']][1]:.2f} with {r['learner']}"
                                  for r in fleet) + ".")
    v3 = ("agrees (and the centralised learner is affected)" if unaffected and team_hit
          else "agrees" if unaffected else "partly")
    claims = [(QUOTES["complexity"], c1, v1), (QUOTES["experience"], c2, v2), (QUOTES["independent"], c3, v3)]
    summary = {"scalability_team_over_independent_time": [min(slower), max(slower)],
               "scalability_refused": refused, "scalability_verdicts": [v1, v2, v3]}
    return claims, summary


def _median(row: dict, sc: Schedule) -> float:
    got = [e if e is not None else np.inf for e in row["first_reached"]]
    return float(np.median(got))


def _fmt_med(row: dict, sc: Schedule) -> str:
    m = _median(row, sc)
    return "∞" if not np.isfinite(m) else f"{m:g}"


def section(data: dict) -> tuple[str, dict]:
    """The report's section: both tables, and the paper's sentences beside the numbers with a verdict."""
    sc = data["schedule"]
    lines = ["## Scalability: independent learners against one centralised learner", "",
             f"*Setting:* regions of 3×3 cells (9×9 grid, 9 regions) and 4×4 cells (12×12 grid, 9 regions), 2–5 "
             f"UAVs, mode 0 with the mobility strategy replaced by `q-learning` (one table of S × 5 per UAV) or "
             f"`team-q-learning` (one table of S^N × 5^N for the fleet), the same α, γ, ε; fading off, so that "
             f"every UAV's best cell is the same in every episode; {sc.runs} runs × {sc.episodes} episodes × "
             f"{sc.steps} steps, seed 1. *Best cells*: the greedy policy of all UAVs, followed together from the "
             "start cells, comes to rest with every UAV on a cell of maximal rate (brute force over its region). "
             f"A team table over {TEAM_CAP_MB} MiB is refused (`plugin.team-q-learning.max_table_mb`), as "
             "`uavsim run` would. Raw data (per learner, fleet, run and episode; the numbers below are computed "
             "from it): [scalability.csv](scalability.csv), [scalability_fleet.csv](scalability_fleet.csv).", "",
             "| region | UAVs | learner | learners × states | Q-tables (bytes) | s per episode | episodes to best cells | at best cells after the last episode |",
             "|---|---|---|---|---|---|---|---|"]
    for r in data["cost"]:
        if r["refused"]:
            timing, last = f"refused (over {TEAM_CAP_MB} MiB)", "—"
        else:
            timing, last = f"{r['s_per_episode'] * 1e3:.1f} ms", f"{r['reached_by_end']}/{sc.runs} runs"
        lines.append(f"| {r['region']} | {r['uavs']} | `{r['learner']}` | {r['learners']} × {r['states']:,} | "
                     f"{r['q_table_bytes']:,} ({_bytes(r['q_table_bytes'])}) | {timing} | {_episodes(r, sc)} | {last} |")
    fleet = data["fleet"]
    lines += ["", f"*Fleet changes* (3×3 cells, 3 UAVs): at the start of episode {fleet[0]['episode']} a sensing UAV "
              "fails for good (`uav_failure`), or a fourth UAV joins (`uav_join`, idle until the emergency centre "
              "re-allocates at the next episode start, as the dynamicity level 1/3 exceeds τ = 0.2). Throughput of "
              "the other UAVs as a share of their best-cell bound T · max_s r_i(s) (the share λ_i cancels), mean "
              "over episodes and its 95% interval over runs; *baseline*: the same runs with the event moved to "
              "the mission's last slot. A shift counts as an impact when it lies outside its 95% interval and is "
              f"at least {100 * NEGLIGIBLE:g}% of the bound (the emergency centre's re-allocation after the change "
              "may move a UAV to another region, which it then learns again).", "",
              "| event | learner | other UAVs | before (%) | after (%) | baseline after (%) | identical before? |",
              "|---|---|---|---|---|---|---|"]
    for r in fleet:
        lines.append(f"| `{r['event']}` | `{r['learner']}` | {', '.join(map(str, r['others']))} | {_pct(r['before'])} | "
                     f"{_pct(r['after'])} | {_pct(r['baseline_after'])} | {'yes' if r['same_before'] else 'no'} |")
    claims, summary = _verdicts(data)
    lines += ["", "| the paper says | this run shows | verdict |", "|---|---|---|"]
    lines += [f"| “{q}” | {shows} | **{verdict}** |" for q, shows, verdict in claims]
    lines.append("")
    return "\n".join(lines), summary
