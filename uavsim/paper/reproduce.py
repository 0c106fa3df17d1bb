"""``uavsim reproduce``: the paper's Table, Part-1, Part-2 and topology figures, and a report.

Everything runs with the defaults of docs/model.md (seed 1). ``--scale paper`` is the
paper's schedule (20 runs x 40 episodes x 6000 steps, the Table at 20 x 40);
``--scale quick`` keeps the paper's grid, episodes and steps with fewer runs,
and times the Table at 2 runs x 4 episodes per column. Every figure is written
as PNG, PDF and the CSV of its data; ``report.md`` puts each of the paper's
statements next to what the run shows (:mod:`uavsim.paper.report`).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from contextlib import contextmanager

from pathlib import Path

import numpy as np

from uavsim.version import __version__
from uavsim.api import compare, open_session
from uavsim.paper.bench import UAVS, compile_kernels, run_table
from uavsim.paper.bestcell import BestCellObserver
from uavsim.engine.batch import Batch, build_world
from uavsim.plugin.registry import choose
from uavsim.viz.figures import per_episode
from uavsim.io.atomic import atomic_write_json
from uavsim.io.results import Results
from uavsim.plugin.modenames import legend
from uavsim.paper.report import write_report
from uavsim.paper.reproduction import (FIGURES, MODES, PART1_WORLD, SCALES, TOPOLOGY_WORLD, Reproduction,  # noqa: F401
                                       ACTIONS, PAPER_QTABLE, PAPER_STATES, Scale,
                                       normalised_sum_throughput, relay_of, uav_labels)
from uavsim.paper.sensitivity import run_sensitivity
from uavsim.physics.topology import Regions
from uavsim.io.provenance import provenance


def part1_scenario(scale: Scale) -> dict:
    return {"name": f"reproduce-part1-{scale.name}", "mode": 0, "runs": scale.runs, "episodes": scale.episodes,
            "steps": scale.steps, "world": dict(PART1_WORLD), "uav": {"count": UAVS}}


def table_rows(table: list[dict]) -> list[dict]:
    """The Table's columns with our state counts and Q-table sizes beside the paper's."""
    rows = []
    for col, paper_states, paper_q in zip(table, PAPER_STATES, PAPER_QTABLE):
        side = int(round(np.sqrt(col["regions"])))
        reg = Regions(grid=(col["grid"], col["grid"]), split=(side, side))
        rows.append({**col, "region_shape": reg.shape, "states": reg.states, "q_table": reg.states * ACTIONS,
                     "paper_states": paper_states, "paper_q_table": paper_q})
    return rows


def allocation(world_overrides: dict) -> dict:
    """Topology and the mode-0 allocation of run 0 for a world (what the topology figures draw)."""
    sess = open_session({"world": world_overrides, "uav": {"count": UAVS}, "runs": 1})
    s = sess.scenario
    world = build_world(s)
    chosen = choose(sess.registry, s, sess.source)
    b = Batch(s, world, chosen, [0], sess.pm.hook, Results(s, labels=[chosen.label]))
    a = b.allocate()[0]
    return {"scenario": s, "regions": world.regions, "nodes": world.nodes, "cells": world.cells,
            "energy": world.energy, "h_uav": s.world.h_uav, "after_cells": a.cells, "region": a.region,
            "relay": int(a.relay), "primary": int(a.primary), "hops": a.hops, "energy_after": a.energy_after}


def simulate_all(scale: Scale, stage) -> tuple[dict, Results, BestCellObserver]:
    """Modes 0-4 on the Part-1 world, with the greedy-policy check on every episode.

    One process (``jobs=1``): the observer must see every episode, and
    observers of worker processes stay in the workers.
    """
    sess = open_session(part1_scenario(scale), source="<reproduce part1>")
    best = BestCellObserver()
    sess.pm.register(best, name="uavsim.reproduce.bestcell")
    with stage("Part-1 and Part-2: modes 0-4 with the greedy-policy check"):
        res = compare(session=sess, modes=tuple(int(m) for m in MODES), jobs=1)
    return sess.scenario, res, best


def _stage_timer(rep_stages: dict, progress):
    @contextmanager
    def stage(name: str):
        if progress:
            progress(f"{name} ...")
        t0 = time.perf_counter()
        yield
        rep_stages[name] = time.perf_counter() - t0
        if progress:
            progress(f"{name}: {rep_stages[name]:.1f} s")

    return stage


# ----------------------------------------------------------------------------- figures

def write_figures(rep: Reproduction, out: Path) -> list[str]:
    from uavsim.paper import paperfigs as pf

    files = []
    t = rep.topology
    files += pf.topology_3d(out, "topology_3d", t["regions"], t["nodes"], t["cells"], t["h_uav"])
    files += pf.topology_2d(out, "topology_2d_before", t["regions"], t["nodes"], t["cells"], t["h_uav"])
    files += pf.topology_2d(out, "topology_2d_after", t["regions"], t["nodes"], t["cells"], t["h_uav"],
                            after=(t["after_cells"], t["region"], t["relay"]))
    res = rep.results
    files += pf.curves(out, "part1_sum_throughput", [("sum over the 5 UAVs", normalised_sum_throughput(rep))],
                       "sum throughput (% of best-cell bound)", scale=100.0, clip=(0, 100))
    names = uav_labels(res)
    per_uav = [
        ("part1_reward", "reward", "accumulated reward (Σβ per episode)", 1.0),
        ("part1_moves", "moves", "moves per episode (count)", 1.0),
        ("part1_lifetime", "lifetime", "lifetime (10³ successful transmissions)", 1e-3),
        ("part1_consumption_rate", "consumption_rate", "energy consumption rate (J/slot)", 1.0),
    ]
    for stem, col, ylabel, scale in per_uav:
        values = res.column(col, "0")
        files += pf.curves(out, stem, [(names[u], values[:, :, u]) for u in range(values.shape[2])], ylabel,
                           scale=scale)
    per_mode = [
        ("part2_sum_throughput", "throughput", "sum throughput (10³ bit/s/Hz·slot)", 1e-3, None),
        ("part2_network_lifetime", "lifetime", "network lifetime (10³ relay transmissions)", 1e-3, None),
        ("part2_consumption_rate", "consumption_rate", "energy consumption rate (J/slot)", 1.0, ("0", "1", "2", "3")),
    ]
    for stem, metric, ylabel, scale, zoom in per_mode:
        label = {m: legend(m, res.names.get(m)) for m in res.labels}
        series = [(label[m], per_episode(res, m, metric)) for m in res.labels]
        inset = [label[m] for m in zoom if m in label] if zoom else None
        files += pf.curves(out, stem, series, ylabel, scale=scale, inset=inset, modes=True)
    reached = rep.best.array("0", "reached")
    files += pf.curves(out, "beyond_best_cell_share", [("all 5 UAVs", reached.mean(axis=2))],
                       "greedy policy at best cell (% of UAVs)", scale=100.0, ylim=(-3, 103), clip=(0, 100))
    gap = rep.best.array("0", "gap")
    files += pf.curves(out, "beyond_best_cell_gap", [(names[u], gap[:, :, u]) for u in range(gap.shape[2])],
                       "throughput gap to best cell (%)", scale=100.0, clip=(0, 100))
    return files


# ----------------------------------------------------------------------------- the whole thing

def run_reproduce(scale: str | Scale, out, progress=None, lock=None, topologies: int = 0) -> dict:
    """Run everything at ``scale`` (``"paper"`` or ``"quick"``), write figures and ``out/report.md``.

    ``progress(message)`` is told when each stage starts and ends. Returns the
    summary also written to ``out/summary.json``. ``lock``: the lock of ``out``
    (:func:`uavsim.io.checkpoint.lock_out`), checked before the first file is written.
    ``topologies`` K >= 2 also judges every claim across K topologies, one run each
    (:mod:`uavsim.paper.topologies`); 0 leaves that out.
    """

    sc = SCALES[scale] if isinstance(scale, str) else scale
    out = Path(out)
    t0 = time.perf_counter()
    stages: dict = {}
    stage = _stage_timer(stages, progress)
    with stage("compile (or load) the slot kernels"):
        compile_kernels()
    scenario, res, best = simulate_all(sc, stage)
    with stage("the paper's open choices: the settings again"):
        sens = run_sensitivity(part1_scenario(sc), res, best)
    with stage(f"Table: 10 columns at {'2 x 4' if sc.table_quick else '20 x 40'} runs x episodes"):
        table = table_rows(run_table(quick=sc.table_quick))
    with stage("topology and allocation (64x64, 16 regions)"):
        topo = allocation(TOPOLOGY_WORLD)
    across = None
    if topologies:
        from uavsim.paper import profiles, topologies as topo_mod

        with stage(f"every claim across {topologies} topologies, one run each"):
            pooled = topo_mod.run(part1_scenario(sc), topologies)
            across = topo_mod.judge(sens.profile(profiles.TEXT), pooled, sc.runs)
    from uavsim.paper import asdrawn, pace, report_profiles, scalability

    paces = pace.run(sc.name, stage)
    rep = Reproduction(sc, scenario, res, best, table=table, topology=topo, stages=stages, sensitivity=sens,
                      scalability=scalability.run(sc.name, stage), judged=report_profiles.judge_all(sens, paces),
                      topologies=across)
    if lock is not None:
        lock.check()  # the lock removed during the computation: another writer may be here
    with stage("figures"):
        files = write_figures(rep, out) + report_profiles.write_figures(rep, out)
    with stage("the figures as the authors' plotting script draws them"):
        files += asdrawn.write_figures(rep, out)
    res.save_csv(out / "episodes.csv")
    sens.write_csv(out / "sensitivity.csv")
    files += report_profiles.write_csvs(rep, out) + scalability.write_csvs(rep.scalability, out)
    if across is not None:
        across.write_csv(out / "topologies_verdicts.csv")
        files.append("topologies_verdicts.csv")
    rep.files = files + ["episodes.csv", "sensitivity.csv"]
    rep.wall_s = time.perf_counter() - t0
    summary = write_report(rep, out)
    summary.update({
        "uavsim_version": __version__, "provenance": provenance(), "scale": sc.name, "python": platform.python_version(),
        "machine": platform.platform(), "wall_s": rep.wall_s, "stages_s": stages,
        "figures": list(FIGURES), "files": rep.files + ["report.md", "summary.json"],
    })
    atomic_write_json(out / "summary.json", summary)
    return summary


def _topologies(text: str) -> int:
    """``--topologies K``: an integer from 2 to 1000 (each is one more run of modes 0-4)."""
    k = int(text) if text.isascii() and text.isdecimal() else None
    if k is None or not 2 <= k <= 1000:
        raise argparse.ArgumentTypeError(f"expected an integer from 2 to 1000, got {text!r}")
    return k


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scale", choices=sorted(SCALES), default="quick",
                   help="quick (default): the paper's setting with 5 runs, the Table at 2 x 4 runs x episodes; "
                        "paper: 20 runs, the Table at 20 x 40")
    p.add_argument("--topologies", type=_topologies, default=0, metavar="K",
                   help="also judge every claim across K topologies (seeds 1..K, one run each), beside the "
                        "intervals within one topology (K >= 2; default: not)")
    p.add_argument("--out", default="reproduce", help="output folder (default: ./reproduce)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")


def main(args) -> int:
    """The ``reproduce`` sub-command (``args`` from :func:`add_arguments`)."""
    quiet = getattr(args, "quiet", False)
    say = None if quiet else (lambda msg: print(f"uavsim reproduce: {msg}", file=sys.stderr, flush=True))
    from uavsim.io.checkpoint import lock_out, prepare_out

    prepare_out(Path(args.out), ["report.md", "summary.json", "episodes.csv"])  # before the first minute of work
    lock = lock_out(Path(args.out))
    summary = run_reproduce(args.scale, args.out, say, lock, topologies=getattr(args, "topologies", 0))
    if not quiet:
        print(f"wrote report.md and {len(summary['files']) - 1} other files to {args.out} "
              f"({summary['wall_s']:.1f} s, scale {summary['scale']})")
    return 0


if __name__ == "__main__":  # python -m uavsim.paper.reproduce [--scale ...]
    parser = argparse.ArgumentParser(prog="uavsim reproduce")
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
