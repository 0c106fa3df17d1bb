"""The building blocks of ``report.md``: a statement of the paper beside what the run shows,
a figure with its setting, and the setting of a section."""

from __future__ import annotations

from dataclasses import dataclass

from uavsim.paper.profiles import TEXT
from uavsim.paper.reproduction import FIGURES
from uavsim.physics.topology import Regions


PAPER_MODE_ORDER_CONSUMPTION = ("0", "3", "1", "2", "4")  # least to most energy consumption rate (Part-2)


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
    return "\n".join(parts)


def setting_text(rep, modes: str, short: bool = False) -> str:
    """The setting of a section (in full) or of one of its figures (``short``)."""
    s = rep.scenario
    reg = Regions(tuple(s["world"]["grid"]), tuple(s["world"]["regions"]))
    head = (f"{reg.grid[0]}×{reg.grid[1]} grid, {reg.count} regions of {reg.shape[0]}×{reg.shape[1]} cells "
            f"({reg.states} states per UAV), {s['uav']['count']} UAVs, {modes}, seed {s['seed']}; "
            f"{s['runs']} runs × {s['episodes']} episodes × {s['steps']} steps")
    if short:
        return (head + "; the other parameters as stated at the top of the section. Line: mean over the "
                f"{s['runs']} runs; band: Student-t 95% confidence interval of that mean.")
    return (head + "; the defaults of docs/model.md "
            f"(Ψ_move = {s['energy']['move_j']:g} J, ψ_tx = {s['energy']['tx_j']:g} J, "
            f"α = {s['learning']['alpha']:g}, γ = {s['learning']['gamma']:g}, ε = {s['learning']['epsilon']:g}, "
            f"β = {s['learning']['beta1']:g}, {s['learning']['beta2']:g}, {s['learning']['beta3']:g}, "
            f"Rayleigh fading redrawn every episode). Line: mean over the {s['runs']} runs; band: Student-t 95% "
            f"confidence interval of that mean.")
