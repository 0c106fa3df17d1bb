"""``report.md`` of ``uavsim reproduce``: every figure, its setting, and the paper's statements beside this run.

The quotes are the paper's Simulation section (and one sentence of its
Conclusion), LaTeX markup written as plain text. Every number next to them is
computed here from the run; a verdict follows a rule stated with it.
"""

from __future__ import annotations

import os


from uavsim.io.atomic import atomic_write_text
from uavsim.io.provenance import describe
# The small statistics live in uavsim.paper.stats (other paper-layer modules use them without importing
# the report); report_parts imports them from here.
from uavsim.paper.stats import ci, change, direction, f, pm, window  # noqa: F401
from uavsim.paper.claims import PAPER_MODE_ORDER_CONSUMPTION, Claim, claims_table, figure_section, order, ranking, setting_text  # noqa: F401
from uavsim.paper.profiles import TEXT
from uavsim.paper.report_parts import beyond_section, part1_section, part2_section
from uavsim.paper.scalability import section as scalability_section


def same_time_verdict(rep, ratio: float) -> str:
    """The Table row's verdict on "the same total simulation time": the claims table's, under the paper's text,
    where the report timed it in alternating pairs (one statement, one verdict); else the ratio of the Table's
    own per-episode times, within 25%."""
    judged = (getattr(rep, "judged", None) or {}).get(("part1_same_time_4x4", TEXT))
    if judged is not None:
        return f"{judged.verdict} ({judged.text()})"
    return "agrees (within 25%)" if 0.8 <= ratio <= 1.25 else "disagrees (more than 25% apart)"


def table_section(rep) -> tuple[str, dict]:
    rows = rep.table
    c0 = rows[0]
    lines = ["## The Table (tab:sim)", "",
             f"Every column runs mode 0 with 5 UAVs, {c0['runs']} runs × {c0['episodes']} episodes, all runs of a "
             "column as the lanes of one SimPy loop, in one process, on this machine "
             f"({rep.machine}). *s/episode* is the column's wall time divided by runs × episodes. The paper's "
             "times are from an AMD Ryzen 9 3900X running the authors' code. Our state counts are computed from "
             "the region geometry (`Regions(...).states`), our Q-table sizes as states × 5 actions.", "",
             "| col | grid | regions | region size | states (ours) | states (paper) | Q-table (ours) | "
             "Q-table (paper) | steps | s/episode (ours) | s/episode (paper) | speed-up |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['column']} | {r['grid']}×{r['grid']} | {r['regions']} | {r['region_shape'][0]}×"
                     f"{r['region_shape'][1]} | {r['states']} | {r['paper_states']} | {r['q_table']} | "
                     f"{r['paper_q_table']} | {r['steps']} | {r['s_per_episode']:.5f} | "
                     f"{r['paper_s_per_episode']:.5f} | {r['speedup']:.0f}× |")
    equal = all(r["states"] == r["paper_states"] and r["q_table"] == r["paper_q_table"] for r in rows)
    ours_total = sum(r["s_per_episode"] for r in rows) * 20 * 40
    paper_total = sum(r["paper_s_per_episode"] for r in rows) * 20 * 40
    sp = [r["speedup"] for r in rows]
    by = {(r["grid"], r["regions"]): r["s_per_episode"] for r in rows}
    r44 = by[(32, 64)] / by[(64, 256)]
    r99 = by[(81, 81)] / by[(27, 9)]
    p44 = 0.25871 / 0.25251
    p99 = 1.28783 / 1.30856
    close = lambda x: 0.8 <= x <= 1.25  # noqa: E731
    caveat = ("" if c0["runs"] == 20 else f" — at {c0['runs']} × {c0['episodes']} a column takes "
              f"{f(min(r['wall_s'] for r in rows), 2)}–{f(max(r['wall_s'] for r in rows), 2)} s, too short for a "
              "reliable ratio; `--scale paper` times 20 × 40")
    claims = [
        Claim("# of States: 9, 16, 81, 16, 64, 16, 64, 256, 81, 729 … Q-Table Size: 45, 80, 405, 80, 320, 80, "
              "320, 1280, 405, 3645",
              "states: " + ", ".join(str(r["states"]) for r in rows) + "; Q-table: "
              + ", ".join(str(r["q_table"]) for r in rows),
              "agrees" if equal else "disagrees"),
        Claim("Simulation parameters and required times for the simulation with 2 UAVs and 6 actions. (caption)",
              "the Q-table sizes are states × 5, i.e. 5 actions, and the text runs 5 UAVs; we run 5 UAVs with 5 "
              "actions (docs/model.md#learning, #runs)", "the caption contradicts the paper's own Table and text"),
        Claim("Timing values are calculated using a system with AMD RYZEN 9 3900X CPU @ 3.8GHz … Measured timing "
              "values are dedicated to each episode and then summed up over all episodes and finally over all "
              "iterations.",
              f"speed-up per column {f(min(sp), 2)}×–{f(max(sp), 2)}×; the whole Table at 20 × 40 would take "
              f"{f(ours_total, 3)} s here at these per-episode times (paper: {f(paper_total / 3600, 3)} h)"
              + ("" if c0["runs"] == 20 else f" — measured at {c0['runs']} × {c0['episodes']}, where fewer "
                 "lanes share each slot's fixed cost, so this overestimates our 20 × 40 time"),
              "faster on every column" if min(sp) > 1 else "slower on some column"),
        Claim("the region size of 4 × 4 in both grid sizes of 32 × 32 and 64 × 64 has the same total simulation "
              "time to fill up the Q-table",
              f"s/episode 32×32/64 regions ÷ 64×64/256 regions = {r44:.2f} (paper {p44:.2f})" + caveat
              + "; timed in repeated alternating pairs and judged by the report's rule under each rule set: "
                "`part1_same_time_4x4`",
              same_time_verdict(rep, r44)),
        Claim("increasing the whole grid size does not necessarily increase the processing time since the "
              "processing time depends on the number of regions and the regions size",
              f"9×9 regions, 600 steps: s/episode 81×81 ÷ 27×27 = {r99:.2f} (paper {p99:.2f}); the cost follows "
              "the steps, the UAVs and the region size, not the grid" + caveat,
              "agrees (within 25%)" if close(r99) else "disagrees (more than 25% apart)"),
    ]
    conv = Claim("Using the emergency center to allocate the task among the UAVs reduces the converging time "
                 "significantly.", "every mode (0–4) gives each UAV one region from the emergency centre, so no run "
                 "converges without it; the Scalability section compares independent learners with one "
                 "centralised learner instead", "untestable")
    judged = (getattr(rep, "judged", None) or {}).get(("part1_converging_time", TEXT))
    if judged is not None:
        conv.verdict = f"{judged.verdict}: {judged.reason}"
    claims.append(conv)
    lines += ["", claims_table(claims, "Table and its paragraph"), ""]
    summary = {"table": [{k: r[k] for k in ("column", "grid", "regions", "steps", "states", "paper_states",
                                             "q_table", "paper_q_table", "s_per_episode", "paper_s_per_episode")}
                         for r in rows], "table_equal": equal}
    return "\n".join(lines), summary


def topology_section(rep) -> str:
    t = rep.topology
    s, reg, n = t["scenario"], t["regions"], t["nodes"]
    pt = lambda p: "(" + ", ".join(f"{v:g}" for v in p) + ")"  # noqa: E731
    sens = [u for u in range(len(t["region"])) if u != t["relay"]]
    setting = (f"{reg.grid[0]}×{reg.grid[1]} grid, {reg.count} regions of {reg.shape[0]}×{reg.shape[1]} cells, "
               f"5 UAVs, seed {s.seed}, the defaults of docs/model.md: the paper's topology figure "
               "(64×64, 16 regions), not the Part-1 world. Cells and altitudes in cell units (1 cell = "
               f"{s.world.cell_m:g} m); UAVs at altitude {t['h_uav']:g}. The allocation is mode 0's "
               "(run 0; mode 0's strategies draw nothing at random, so every run has it).")
    init = "; ".join(f"UAV {u} at {pt(c)} with {e:.0f} J" for u, (c, e) in enumerate(zip(t["cells"], t["energy"])))
    after = (f"primary region {t['primary']} (best unfaded R_PU at its centre), relay UAV {t['relay']} "
             f"({t['energy_after'][t['relay']]:.0f} J left after {t['hops'][t['relay']]} hops); sensing: "
             + ", ".join(f"UAV {u} → region {t['region'][u]} ({t['hops'][u]} hops)" for u in sens))
    nodes_claim = Claim(
        "First, a pair of ground-based transmitter-receiver as the primary users and an aerial-based emergency "
        "center (e.g. an HAP) are located in random locations.",
        f"PT {pt(n['pt'])}, PR {pt(n['pr'])}, EC {pt(n['ec'])}: the fixed positions of the authors' code "
        "(docs/model.md#world); `world.nodes = \"random\"` draws them from the seed instead",
        "differs by design (docs/model.md#world)")
    c3d = [nodes_claim,
           Claim("Figure (a) shows the 3 dimensional topology for all UAVs with a random initialization",
                 init, "agrees"),
           Claim("Red, blue, and green nodes specify the emergency, primary, and UAV users, respectively.",
                 "EC red (square), PT/PR blue (triangles), UAVs green", "agrees")]
    c2b = [Claim("Figure (b) demonstrates the initial point but in a Z plane.",
                 "the same initial cells seen from above, region borders dashed, region numbers in the corners",
                 "agrees")]
    c2a = [Claim("Finally, Figure (c) shows the 2D topology for the UAV after the emergency center made decision "
                 "about the region assignments.", after, "agrees"),
           Claim("Topology in 2D and 3D for 5 UAVs in a 64 × 64 grid size and 16 regions (caption)",
                 "drawn for 64×64 and 16 regions with 5 UAVs; the primary region is shaded blue and the sensing "
                 "regions green, the relay is the star", "agrees")]
    ref = "fig:topology"
    return "\n".join(["## Topology (fig:topology)", "",
                      figure_section(rep, "topology_3d", setting, c3d, ref),
                      figure_section(rep, "topology_2d_before", setting, c2b, ref),
                      figure_section(rep, "topology_2d_after", setting, c2a, ref)])


def provenance_section() -> str:
    """Which software and machine made the report (also in summary.json's ``provenance``)."""
    lines = describe()
    return "\n".join(["## Provenance", "", "This report was made by " + lines[0] + ", on", "",
                      *(f"- {line}" for line in lines[1:]), "",
                      "Every simulated number above (not the wall times) is the same on any x86-64 CPU with these "
                      "versions (see docs/guide/reproducibility.md#the-same-bytes-on-every-machine).", ""])


def write_report(rep, out) -> dict:
    """Write ``out/report.md``; return the headline numbers for ``summary.json``."""
    import platform

    rep.machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    sc = rep.scale

    table, s_table = table_section(rep)
    p1, s1 = part1_section(rep)
    p2, s2 = part2_section(rep)
    bey, s3 = beyond_section(rep)

    scal, s4 = scalability_section(rep.scalability)
    stages = "; ".join(f"{k} {v:.1f} s" for k, v in rep.stages.items())
    head = [
        "# uavsim reproduces Shamsoshoara et al., IEEE Access 8 (2020)", "",
        f"`uavsim reproduce --scale {sc.name}`: **wall time {rep.wall_s:.1f} s** on this machine "
        f"({rep.machine}; load average {os.getloadavg()[0]:.2f} at the end: wall times grow with other work on "
        f"the machine); stages: {stages}.", "",
        f"Scale *{sc.name}*: Part-1 and Part-2 at {sc.runs} runs × {sc.episodes} episodes × {sc.steps} steps "
        f"(the paper: 20 × 40 × 6000), the Table at {'2 × 4' if sc.table_quick else '20 × 40'} runs × episodes "
        "per column (the paper: 20 × 40). Every number below is computed by this run; the quotes are the "
        "paper's Simulation section (LaTeX written as text). A verdict says where this run agrees with the "
        "paper and where it does not. The data of every figure is in its CSV, the run's rows in "
        "[episodes.csv](episodes.csv) (all modes) and the headline numbers in [summary.json](summary.json).", "",
    ]
    from uavsim.paper import report_profiles

    prof = [report_profiles.section(rep)] if rep.judged else []
    text = "\n".join(head + [table, topology_section(rep), p1, p2, bey] + prof + [scal]
                     + ([rep.sensitivity.section()] if rep.sensitivity is not None else [])
                     + ([rep.topologies.section()] if rep.topologies is not None else []) + [provenance_section()])
    atomic_write_text(out / "report.md", text.rstrip() + "\n")
    return {**s_table, **s1, **s2, **s3, **s4, **(report_profiles.summary(rep) if rep.judged else {})}
