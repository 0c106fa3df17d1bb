"""The claims table of the paper's Simulation section, and the building blocks of ``report.md``: a
statement of the paper beside what the run shows, a figure with its setting, and the setting of a section.

:data:`PAPER_CLAIMS` holds every claim the Simulation section (and one sentence of its Conclusion) makes
about its results: its key, where the paper says it, the start of its quote, the figure whose
``STEM_verdicts.csv`` holds its tests, one line of why it comes out as it does, and

* ``margin``: for a claim that something has *no effect*, the equivalence margin as a share of the
  reference side's mean (:mod:`uavsim.paper.verdicts` judges it by TOST);
* ``drawn``: for a claim whose number the authors' plotting script made, the figure stem of that
  transform in :data:`uavsim.paper.asdrawn.TRANSFORMS` (judged on the raw data for what it can say);
* ``untestable``: for a claim no run of modes 0-4 can test, the reason;
* ``on``: what its tests are measured on: ``"modes"``, the runs of modes 0-4 of the Part-1/Part-2 world
  (:mod:`uavsim.paper.verdicts`), or ``"pace"``, the timings and fleet changes :mod:`uavsim.paper.pace`
  measures under each rule set.

The parameters the section states (powers, Ψ, ψ, σ², α, γ, ε, batteries) are the defaults of
docs/model.md, not claims; the Table's and the topology figure's statements are compared in their own
sections of the report.
"""

from __future__ import annotations

from dataclasses import dataclass

from uavsim.paper.profiles import TEXT
from uavsim.paper.reproduction import FIGURES
from uavsim.physics.topology import Regions
from uavsim.paper.scalability import NEGLIGIBLE


PAPER_MODE_ORDER_CONSUMPTION = ("0", "3", "1", "2", "4")  # least to most energy consumption rate (Part-2)


@dataclass(frozen=True)
class PaperClaim:
    key: str
    ref: str  # the paper's figure label (or section) the claim is about
    quote: str  # the start of the quote as report.md gives it
    figure: str  # the figure stem whose STEM_verdicts.csv holds its tests
    why: str  # one line: what in the model decides it
    margin: float | None = None  # "no effect": equivalence margin, share of the reference side's mean
    drawn: str | None = None  # the number is the authors' plotting script's: stem in asdrawn.TRANSFORMS
    untestable: str = ""  # no run of modes 0-4 can test it: why
    on: str = "modes"  # "modes": the runs of modes 0-4; "pace": uavsim.paper.pace's measurements
    margin_of: str = "mode 0's mean"  # what the margin is a share of (a "no effect" claim)


PAPER_CLAIMS = (
    PaperClaim("part1_throughput_rises", "fig:sumutility", "the UAVs start learning the optimal locations",
               "part1_sum_throughput",
               "every episode starts from the region centres and the UAVs find their best cells within the first "
               "one, so later episodes can gain only what exploration (ε) stops costing."),
    PaperClaim("part1_normalised_rate", "fig:sumutility", "Since the values of throughput depend also on the location",
               "part1_sum_throughput",
               "the authors' figure min–max normalises each UAV's throughput, which spans 0 to 1 whatever the curve "
               "does; the raw curves can say only whether each UAV's throughput rises at all, and whether after "
               "episode 1.", drawn="part1_sum_throughput"),
    PaperClaim("part1_reward_rises", "fig:reward", "the agents start the learning and the exploring", "part1_reward",
               "a settled UAV's reward per episode is β2 per stay plus β1 or β3 per exploring move, so it changes "
               "over the episodes only if ε or β2 do."),
    PaperClaim("part1_reward_alike", "fig:reward", "there is no correlation between the UAVs", "part1_reward",
               "each UAV's reward follows the rate field of its own region: where neighbouring cells have equal "
               "rates every move between them earns β3, elsewhere it does not."),
    PaperClaim("part1_fewer_moves", "fig:movement", "the expectation is to have less mobility", "part1_moves",
               "with a constant ε a UAV takes a random action in about ε·T slots of every episode whatever it has "
               "learnt, so only a decaying ε lets the moves fall."),
    PaperClaim("part1_moves_2000_500", "fig:movement", "At the early episodes, most UAVs took around 2000",
               "part1_moves",
               "the authors' script draws UAV i's moves as offset_i + span_i · normalize(moves_i), so every falling "
               "curve reads about 2,250 → 100; the raw counts can say only whether they fall, and when.",
               drawn="part1_moves"),
    PaperClaim("part1_lifetime_rises", "fig:lifetime", "at the early episodes, because of more movements",
               "part1_lifetime",
               "lifetime = transmissions + ⌊energy left / ψ_tx⌋ rises only if a UAV spends less on moves in later "
               "episodes, which needs fewer moves or costlier ones to save."),
    PaperClaim("part1_relay_longest_life", "fig:lifetime", "Based on the emergency center search algorithm, UAV[4]",
               "part1_lifetime",
               "every UAV pays the same ψ_tx per slot, so the relay lives longest only if it starts with the most "
               "energy after its flight and moves no more than the others."),
    PaperClaim("part1_relay_least_consumption", "fig:consumptionrate", "Based on the figure, UAV[4] has the least",
               "part1_consumption_rate",
               "every UAV pays the same ψ_tx per slot, so consumption rates differ only by Ψ_move times the moves "
               "per slot: the relay consumes least only if it moves least."),
    PaperClaim("part1_processing_pace", "tab:sim", "Unlike the exponential behavior in [shamsoshoara2019solution], "
               "the processing time in this work is not increasing at the same pace", "table_timing",
               "an independent learner's slot costs the same whatever the fleet, while one centralised table of "
               "S^N × 5^N is searched by every step: its time grows with N, from 2 to 4 UAVs here.", on="pace"),
    PaperClaim("part1_same_time_4x4", "tab:sim", "the region size of 4 × 4 in both grid sizes of 32 × 32 and 64 × 64 "
               "has the same total simulation time", "table_timing",
               "with 5 UAVs in regions of 4×4 cells each slot does the same work; the larger grid costs only its "
               "larger rate maps and the centre's choice among 256 regions instead of 64, once per run (the paper's "
               "two times differ by 2.5%).",
               margin=0.10, on="pace", margin_of="the 64×64 column's wall time"),
    PaperClaim("part1_agents_independent", "tab:sim", "the behavior of one agent does not affect the other ones",
               "scalability",
               "a sensing UAV's rate depends on its own cell and time share only; a failure or a join changes the "
               "shares and, through the centre's re-allocation at the next episode start, may move a UAV to "
               "another region, which it then learns again.", margin=NEGLIGIBLE, on="pace",
               margin_of="the other UAVs' best-cell bound"),
    PaperClaim("part1_converging_time", "tab:sim", "Using the emergency center to allocate the task among the UAVs",
               "part1_sum_throughput",
               "in every mode the emergency centre gives each UAV its own region; the Scalability section compares "
               "independent learners with one centralised learner instead.",
               untestable="no mode runs without the emergency centre's allocation (modes 0-4 all give each UAV "
                          "one region), so no run has a converging time without it to compare with"),
    PaperClaim("part2_modes01_top", "fig:Modes_throughput", "In cases 0 and 1, the optimal summation throughput",
               "part2_sum_throughput",
               "the authors' figure divides modes 2 and 3 by 67 and 70, so their lines lie below modes 0 and 1 "
               "whatever was measured; the raw sums say whether the primary region puts 0 and 1 on top.",
               drawn="part2_sum_throughput"),
    PaperClaim("part2_mode1_as_mode0", "fig:Modes_throughput", "However, the UAVs are chosen randomly in case 1",
               "part2_sum_throughput",
               "an episode of 6000 slots costs 3000 J of transmissions plus Ψ_move per move, so a random relay left "
               "with less than that after its flight dies before the episode ends, and the sensing UAVs lose the "
               "spectrum with it.", margin=0.01),
    PaperClaim("part2_modes23_lower", "fig:Modes_throughput", "On the other hand, in cases 2 and 3",
               "part2_sum_throughput",
               "the authors' figure divides modes 2 and 3 by 67 and 70; the raw sums depend on where the random "
               "draw puts the relay relative to PT and PR.", drawn="part2_sum_throughput"),
    PaperClaim("part2_mode4_worst", "fig:Modes_throughput", "Obviously, case 4 with all random actions",
               "part2_sum_throughput",
               "a random walk never rests at the best cell and pays Ψ_move on four of five slots (dividing modes 2 "
               "and 3 only lowers them, so the raw test is the claim)."),
    PaperClaim("part2_mode0_longest_life", "fig:Mode_lifetime", "Case 0, the proposed method, has the longest",
               "part2_network_lifetime",
               "network lifetime is the relay's; the max-residual-energy relay of modes 0 and 3 starts with the "
               "most energy, and which of the two lives longer depends on the flight to the region."),
    PaperClaim("part2_modes03_live_longer", "fig:Mode_lifetime", "cases 0 and 3 where the emergency center",
               "part2_network_lifetime",
               "modes 0 and 3 pick the relay with the most energy after the flight; the others pick it at random."),
    PaperClaim("part2_regions_affect_life", "fig:Mode_lifetime", "Moreover, choosing the regions also affects",
               "part2_network_lifetime",
               "the primary region sets the relay's flight, and thereby its energy at the start of every episode."),
    PaperClaim("part2_decisions_lifetime", "fig:Mode_lifetime", "It shows that the emergency center's decisions",
               "part2_network_lifetime",
               "the centre's choices set the relay's energy after its flight (lifetime) and which regions are "
               "sensed (throughput); a relay that dies early costs both."),
    PaperClaim("part2_consumption_order", "fig:Modes_energyconsump", "the proposed method (case 0) has the least",
               "part2_consumption_rate",
               "ψ_tx is the same in every mode, so the modes differ only through moves and deaths; the random walk "
               "(mode 4) moves most."),
    PaperClaim("beyond_greedy_at_best_cell", "Conclusion", "The simulation results show that after a certain",
               "beyond_best_cell_share",
               "a greedy walk that meets two cells of equal best Q-value can cycle between them instead of "
               "resting, which exploration, fading and the betas all influence."),
    PaperClaim("beyond_gap_shrinks", "fig:sumutility", "they converge faster to the best or optimal location",
               "beyond_best_cell_gap",
               "the gap is mostly the slots lost to exploration, the same ε·T in every episode unless ε decays."),
)
CLAIM = {c.key: c for c in PAPER_CLAIMS}
#: The claims judged on the runs of modes 0-4 (the sensitivity settings and the topologies judge these).
MODE_CLAIMS = tuple(c for c in PAPER_CLAIMS if c.on == "modes")


@dataclass
class Claim:
    quote: str
    shows: str
    verdict: str
    key: str = ""  # a claim of uavsim.paper.verdicts: its verdict is the single rule's (paper text profile)


def ranking(values: dict[str, float], reverse: bool = True) -> list[str]:
    return sorted(values, key=lambda m: values[m], reverse=reverse)


def order(labels) -> str:
    return " > ".join(labels)


def claims_table(claims: list[Claim], ref: str) -> str:
    lines = [f"| the paper says ({ref}) | this run shows | verdict |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| “{c.quote}” | {c.shows} | **{c.verdict}** |")
    return "\n".join(lines)


def figure_section(rep, stem: str, setting: str, claims: list[Claim], ref: str) -> str:
    title = FIGURES[stem]
    judged = getattr(rep, "judged", None) or {}
    keyed = [c for c in claims if c.key and (c.key, TEXT) in judged]
    for c in keyed:  # the single rule decides (uavsim.paper.verdicts); the numbers it used go beside
        j = judged[(c.key, TEXT)]
        c.shows, c.verdict = f"{c.shows}. Rule: {j.text()}", j.verdict
    files = f"[{stem}.png]({stem}.png) · [{stem}.pdf]({stem}.pdf) · [{stem}.csv]({stem}.csv)"
    if keyed:
        files += f" · verdicts' inputs: [{stem}_verdicts.csv]({stem}_verdicts.csv)"
    parts = [f"### {title}", "", f"![{title}]({stem}.png)", "", f"*Setting:* {setting} Files: {files}", ""]
    if claims:
        parts += [claims_table(claims, ref), ""]
    from uavsim.paper.asdrawn import TRANSFORMS, section_text

    if stem in TRANSFORMS:  # the same data through the authors' plotting script, beside the raw figure
        parts += [section_text(stem), ""]
    return "\n".join(parts)


def setting_text(rep, modes: str, short: bool = False) -> str:
    """The setting of a section (in full) or of one of its figures (``short``)."""
    s = rep.scenario
    reg = Regions(tuple(s.world.grid), tuple(s.world.regions))
    head = (f"{reg.grid[0]}×{reg.grid[1]} grid, {reg.count} regions of {reg.shape[0]}×{reg.shape[1]} cells "
            f"({reg.states} states per UAV), {s.uav.count} UAVs, {modes}, seed {s.seed}; "
            f"{s.runs} runs × {s.episodes} episodes × {s.steps} steps")
    if short:
        return (head + "; the other parameters as stated at the top of the section. Line: mean over the "
                f"{s.runs} runs; band: Student-t 95% confidence interval of that mean.")
    return (head + "; the defaults of docs/model.md "
            f"(Ψ_move = {s.energy.move_j:g} J, ψ_tx = {s.energy.tx_j:g} J, "
            f"α = {s.learning.alpha:g}, γ = {s.learning.gamma:g}, ε = {s.learning.epsilon:g}, "
            f"β = {s.learning.beta1:g}, {s.learning.beta2:g}, {s.learning.beta3:g}, "
            f"Rayleigh fading redrawn every episode). Line: mean over the {s.runs} runs; band: Student-t 95% "
            f"confidence interval of that mean.")
