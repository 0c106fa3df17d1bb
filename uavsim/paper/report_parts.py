"""The sections of ``report.md`` on the simulated episodes: Part-1, Part-2 and beyond the paper.

Each function returns its markdown and the headline numbers for ``summary.json``.
"""

from __future__ import annotations

import numpy as np

from uavsim.viz.figures import per_episode
from uavsim.paper import asdrawn
from uavsim.paper.stats import paired as _paired
from uavsim.paper.claims import PAPER_MODE_ORDER_CONSUMPTION, Claim, figure_section, order, ranking, setting_text
from uavsim.paper.reproduction import normalised_sum_throughput, relay_of
from uavsim.paper.stats import change, direction, f, pm


def keyed(claims: list[Claim], *keys) -> None:
    """Name the claims of :mod:`uavsim.paper.verdicts` (None: a claim the single rule does not judge)."""
    for c, k in zip(claims, keys):
        c.key = k or ""


def part1_section(rep) -> tuple[str, dict]:
    res, s = rep.results, rep.scenario
    R = s.runs
    relays = relay_of(res)
    relay = int(np.bincount(relays).argmax())
    uavs = res.column("throughput", "0").shape[2]
    col = {m: res.column(m, "0") for m in ("reward", "moves", "lifetime", "consumption_rate")}
    setting = setting_text(rep, "mode 0 (proposed)", short=True)
    regions = res.column("region", "0")[:, 0, :].astype(int)
    same = bool((regions == regions[:1]).all() and (relays == relays[0]).all())
    alloc = (f"Allocation (mode 0, {f'the same in all {R} runs' if same else 'run 0; other runs differ'}): "
             f"primary region {regions[0, relays[0]]}, relay UAV {relays[0]}; "
             + ", ".join(f"UAV {u} → region {regions[0, u]}" for u in range(uavs) if u != relays[0]) + ".")
    out = ["## Part-1", "", "> In the first part of the simulation, we evaluated the performance of the proposed "
           "method with 5 UAVs in a 81 × 81 grid plane with 9 predefined regions. Each region has 27 cells in "
           "length and 27 cells in width which means it covers an area of 729 cells that is equal to the number "
           "of states for each UAV.", "", f"This run: {setting_text(rep, 'mode 0 (proposed)')} {alloc}", ""]
    summary: dict = {"part1_relay": relay}
    best = rep.best
    bound = best.array("0", "best_rate").sum(axis=2)
    at_start = float((best.array("0", "start_rate").sum(axis=2) / bound).mean())
    at_worst = float((best.array("0", "worst_rate").sum(axis=2) / bound).mean())

    norm = normalised_sum_throughput(rep)
    c = change(norm)
    summary["part1_norm_throughput"] = {"first": c["first"], "last": c["last"], "at_start_cells": at_start}
    claims = [
        Claim("In this sample scenario, UAV[4] is the relay UAV and the rest of them are the sensing UAVs.",
              f"the relay is UAV {relay} in {int((relays == relay).sum())}/{R} runs",
              "agrees" if relay == 4 else "differs: which index relays depends on the random initial draw"),
        Claim("Since the values of throughput depend also on the location of the allocated regions, the plot "
              "shows the normalized rate for UAVs",
              "we normalise the episode's sum throughput by its best-cell bound T · Σ_i max_s r_i(s) (every UAV "
              "at the best cell of its region for all T slots; the relay's map with the episode's fading). "
              f"Hovering at the start cells (the region centres) would give {f(100 * at_start, 3)}% of it, at the "
              f"worst cells {f(100 * at_worst, 3)}%. The paper does not say what it normalises by; the authors' "
              "plotting script min–max normalises each UAV's curve over the episodes (sensorsimulation.py:431–439, "
              "see the as-drawn panel below)",
              "drawn by the authors' plotting script"),
        Claim("the UAVs start learning the optimal locations for transmission as the steps proceed. At the final "
              "episodes, there are more experienced state-action values in the Q-table for each UAV, as a "
              "result, they converge faster to the best or optimal location for maximizing the individual "
              "throughput.",
              f"episodes 1–{c['k']}: {f(100 * c['first'], 4)}% of the bound; last {c['k']}: "
              f"{f(100 * c['last'], 4)}%; paired change {pm(c, 2, 100)} points ({direction(c)}). Episode 1 is "
              f"already at {f(100 * norm[:, 0].mean(), 4)}%: the UAVs find their best cells within the first "
              "episode, so the curve has little left to climb",
              "agrees" if c["up"] else "disagrees: no significant rise over the episodes" if not c["down"]
              else "disagrees: it falls"),
    ]
    keyed(claims, None, 'part1_normalised_rate', 'part1_throughput_rises')
    out.append(figure_section(rep, "part1_sum_throughput", setting, claims, "fig:sumutility"))

    ch = {m: [change(col[m][:, :, u]) for u in range(uavs)] for m in col}
    name = lambda u: f"UAV {u}{' (relay)' if u == relay else ''}"  # noqa: E731
    per = lambda m, digits=3: "; ".join(  # noqa: E731
        f"{name(u)} {f(c['first'], digits)} → {f(c['last'], digits)}" for u, c in enumerate(ch[m]))
    k = ch["reward"][0]["k"]
    ups = sum(c["up"] for c in ch["reward"])
    dirs = {direction(c) for c in ch["reward"]}
    signs = {bool(c["last"] > 0) for c in ch["reward"]}
    ties = best.array("0", "ties").min(axis=(0, 1))
    tied = [u for u in range(uavs) if ties[u] > 1]
    why = (" Cells of equal, best rate: " + ", ".join(f"UAV {u} has {int(ties[u])}" for u in tied)
           + "; a move between two of them earns β3 = −1 (moved, rate not higher), in both directions"
           if tied else "")
    claims = [
        Claim("the agents start the learning and the exploring at lower episodes and because of that, they gain "
              "more random rewards which can be negative or positive. … Hence, they will earn more positive "
              "reward compared to the initial episodes.",
              f"mean accumulated reward, episodes 1–{k} → last {k}: {per('reward')}; significant rise for "
              f"{ups}/{uavs} UAVs",
              "agrees" if ups == uavs else "partly: not every UAV" if ups else "disagrees: no UAV's reward rises"),
        Claim("there is no correlation between the UAVs and they follow the same reward function for updating, "
              "as a result, they show the same behavior for the accumulative reward.",
              "trend per UAV: " + ", ".join(f"UAV {u} {direction(c)}" for u, c in enumerate(ch["reward"]))
              + "; sign over the last episodes: " + ", ".join(f"UAV {u} {'+' if c['last'] > 0 else '−'}"
                                                              for u, c in enumerate(ch["reward"])) + "." + why,
              "agrees" if len(dirs) == 1 and len(signs) == 1 else "disagrees: the UAVs behave differently"),
    ]
    keyed(claims, 'part1_reward_rises', 'part1_reward_alike')
    out.append(figure_section(rep, "part1_reward", setting, claims, "fig:reward"))

    early = sum(1500 <= c["first"] <= 2500 for c in ch["moves"])
    late = sum(c["last"] < 500 for c in ch["moves"])
    fewer = sum(c["down"] for c in ch["moves"])
    most = lambda n: n > uavs / 2  # noqa: E731
    eps = s.learning.epsilon
    summary["part1_moves"] = {"first": [c["first"] for c in ch["moves"]], "last": [c["last"] for c in ch["moves"]]}
    drawn_moves = asdrawn.moves_rescaled(col["moves"].mean(axis=0)) if uavs == 5 else None
    as_drawn = ("" if drawn_moves is None else "; through the authors' plotting script (sensorsimulation.py:454–462) "
                "the same means are drawn as " + "; ".join(
                    f"UAV {u} {f(drawn_moves[0, u], 4)} → {f(drawn_moves[-k:, u].mean(), 4)}" for u in range(uavs)))
    claims = [
        Claim("the expectation is to have less mobility at the final episodes.",
              f"significantly fewer moves in the last {k} episodes than in the first {k} for {fewer}/{uavs} UAVs",
              "agrees" if fewer == uavs else "partly" if fewer else "disagrees"),
        Claim("At the early episodes, most UAVs took around 2000 actions for mobility, while at the final episodes "
              "this number is less than 500 which shows their intention to be more stable.",
              f"moves per episode, episodes 1–{k} → last {k}: {per('moves')}; {early}/{uavs} UAVs within "
              f"2000 ± 25% early, {late}/{uavs} below 500 late. With a constant ε = {eps:g} a UAV takes a random "
              f"action in about {f(eps * s.steps, 3)} of the {s.steps} slots of every episode whatever it "
              "has learnt, so its move count cannot fall towards 0" + as_drawn,
              "agrees" if most(early) and most(late) else
              "disagrees: " + ", ".join(x for x, ok in (("not around 2000 early", most(early)),
                                                         ("not below 500 late", most(late))) if not ok)),
    ]
    keyed(claims, 'part1_fewer_moves', 'part1_moves_2000_500')
    out.append(figure_section(rep, "part1_moves", setting, claims, "fig:movement"))

    life_mean = col["lifetime"].mean(axis=(0, 1))
    life_rank = int((life_mean > life_mean[relay]).sum()) + 1
    rises = sum(c["up"] for c in ch["lifetime"])
    claims = [
        Claim("at the early episodes, because of more movements, the UAVs are more prone to higher energy "
              "consumption rates and at the final episodes, they are more stable in their locations and the only "
              "cost for energy is the transmission.",
              f"lifetime per episode, episodes 1–{k} → last {k}: {per('lifetime', 5)}; significant rise for "
              f"{rises}/{uavs} UAVs",
              "agrees" if rises == uavs else "partly" if rises else "disagrees: no UAV's lifetime rises"),
        Claim("Based on the emergency center search algorithm, UAV[4] was the most suitable one to relay and it "
              "has the best lifetime among all UAVs in the network.",
              "mean lifetime over all episodes and runs: " + ", ".join(
                  f"{name(u)} {f(v, 5)}" for u, v in enumerate(life_mean)) + f"; the relay ranks {life_rank} of {uavs}",
              "agrees" if life_rank == 1 else f"disagrees: the relay ranks {life_rank} of {uavs}"),
    ]
    keyed(claims, 'part1_lifetime_rises', 'part1_relay_longest_life')
    out.append(figure_section(rep, "part1_lifetime", setting + " Lifetime = transmissions + ⌊energy left / ψ_tx⌋ "
                       "(docs/model.md#metrics).", claims, "fig:lifetime"))

    cons = col["consumption_rate"].mean(axis=(0, 1))
    cons_rank = int((cons < cons[relay]).sum()) + 1
    least = int(np.argmin(cons))
    summary["part1_relay_ranks"] = {"lifetime": life_rank, "consumption_least": cons_rank}
    claims = [
        Claim("Based on the figure, UAV[4] has the least energy consumption rate among all UAVs since it performs "
              "the task as a relay for the primary (terrestrial) network.",
              "mean consumption rate over all episodes and runs (J/slot): " + ", ".join(
                  f"{name(u)} {f(v, 4)}" for u, v in enumerate(cons))
              + f"; the relay ranks {cons_rank} of {uavs} from the least",
              "agrees" if cons_rank == 1 else
              f"disagrees: UAV {least} consumes less than the relay ({f(100 * (cons[relay] / cons[least] - 1), 2)}% "
              "less)"),
    ]
    keyed(claims, 'part1_relay_least_consumption')
    out.append(figure_section(rep, "part1_consumption_rate", setting + " Consumption rate = (energy at the start − "
                       "energy after slot ⌊0.75 T⌋) / ⌊0.75 T⌋ (docs/model.md#metrics).", claims,
                       "fig:consumptionrate"))
    return "\n".join(out), summary


def _role_throughput(res, label: str, w: int) -> tuple[float, float]:
    """Mean relay and sensing throughput per episode over the last ``w`` episodes."""
    thr, role = res.column("throughput", label)[:, -w:], res.column("role", label)[:, -w:]
    relay = np.where(role == "relay", thr, 0.0).sum(axis=2)
    return float(relay.mean()), float((thr.sum(axis=2) - relay).mean())


def part2_section(rep) -> tuple[str, dict]:
    res, s = rep.results, rep.scenario
    E = s.episodes
    w = min(10, E)
    labels = list(res.labels)
    setting = setting_text(rep, "modes 0–4 (docs/model.md#modes), the same topology and seed", short=True)
    data = {m: {k: per_episode(res, m, k) for k in ("throughput", "lifetime", "consumption_rate")} for m in labels}
    tail = {m: float(data[m]["throughput"][:, -w:].mean()) for m in labels}
    run_tail = lambda m, k: data[m][k][:, -w:].mean(axis=1)  # noqa: E731
    run_all = lambda m, k: data[m][k].mean(axis=1)  # noqa: E731
    everything = {k: {m: float(data[m][k].mean()) for m in labels} for k in ("lifetime", "consumption_rate")}
    out = ["## Part-2", "",
           f"This run: {setting_text(rep, 'modes 0–4 (docs/model.md#modes), the same topology and seed')} "
           "Modes 1 and 2 draw their random choices per run, so their runs differ in allocation too.", ""]

    thr = tail
    rank = ranking(thr)
    d01, h01, sig01 = _paired(run_tail("0", "throughput"), run_tail("1", "throughput"))
    top01 = set(rank[:2]) == {"0", "1"}
    low23 = max(thr["2"], thr["3"]) < min(thr["0"], thr["1"])
    vals = ", ".join(f"mode {m} {f(thr[m] / 1e3, 4)}" for m in labels)
    split = {m: _role_throughput(res, m, w) for m in labels}
    split_txt = "; relay + sensing parts: " + ", ".join(
        f"mode {m} {f(split[m][0] / 1e3, 3)} + {f(split[m][1] / 1e3, 3)}" for m in labels)
    claims = [
        Claim("In cases 0 and 1, the optimal summation throughput is derived when the emergency center considers "
              "the critical region as a priority for the UAVs.",
              f"mean sum throughput over the last {w} episodes (10³ bit/s/Hz·slot): {vals}; ranking "
              f"{order(rank)}{split_txt}",
              "agrees" if top01 else "disagrees: modes 0 and 1 are not the top two"),
        Claim("However, the UAVs are chosen randomly in case 1 which does not affect the throughput.",
              f"mode 1 − mode 0 over the last {w} episodes, paired by run: {f(d01 / 1e3, 3)} ± {f(h01 / 1e3, 2)} "
              f"×10³ ({f(100 * d01 / thr['0'], 2)}%)",
              f"disagrees: mode 1 is {f(abs(100 * d01 / thr['0']), 2)}% {'lower' if d01 < 0 else 'higher'} "
              "(the 95% CI excludes 0)" if sig01 else "agrees (the 95% CI contains 0)"),
        Claim("On the other hand, in cases 2 and 3, the throughput is decreased since the regions are chosen "
              "randomly still the emergency center allocated the UAVs wisely based on the bipartite graph "
              "matching.",
              "below both modes 0 and 1: " + ", ".join(
                  f"mode {m} {'yes' if thr[m] < min(thr['0'], thr['1']) else 'no'}" for m in ("2", "3"))
              + "; as the authors' plotting script draws them (÷ 67 and ÷ 70, sensorsimulation.py:628, 630): "
              + ", ".join(f"mode {m} {f(thr[m] / asdrawn.THROUGHPUT_DIVISOR[m] / 1e3, 4)}" for m in ("2", "3"))
              + " (10³)",
              "agrees" if low23 else "disagrees" if all(thr[m] >= min(thr["0"], thr["1"]) for m in ("2", "3"))
              else "partly"),
        Claim("Obviously, case 4 with all random actions has the worst performance.",
              f"lowest mode: {rank[-1]}", "agrees" if rank[-1] == "4" else f"disagrees: mode {rank[-1]} is lowest"),
    ]
    keyed(claims, 'part2_modes01_top', 'part2_mode1_as_mode0', 'part2_modes23_lower', 'part2_mode4_worst')
    out.append(figure_section(rep, "part2_sum_throughput", setting, claims, "fig:Modes_throughput"))

    best_ep = np.array([[data[m]["lifetime"][:, e].mean() for m in labels] for e in range(E)])
    zero_best = int(sum(best_ep[e, labels.index("0")] >= best_ep[e].max() * (1 - 1e-12) for e in range(E)))
    winners = {labels[i]: int((best_ep.argmax(axis=1) == i).sum()) for i in range(len(labels))}
    lv = everything["lifetime"]
    good = min(lv["0"], lv["3"]) > max(lv["1"], lv["2"], lv["4"])
    d30, h30, sig30 = _paired(run_all("0", "lifetime"), run_all("3", "lifetime"))
    d21, h21, sig21 = _paired(run_all("1", "lifetime"), run_all("2", "lifetime"))
    claims = [
        Claim("Case 0, the proposed method, has the longest lifetime in all episodes.",
              f"mode 0 has the longest mean lifetime (ties included) in {zero_best}/{E} episodes (longest per "
              "episode: " + ", ".join(f"mode {m} {n}" for m, n in winners.items() if n) + "); mean over all "
              "episodes: " + ", ".join(f"mode {m} {f(lv[m], 5)}" for m in labels),
              "agrees" if zero_best == E else f"disagrees: only in {zero_best}/{E} episodes"),
        Claim("cases 0 and 3 where the emergency center chooses the optimal UAVs, the lifetime is significantly "
              "enhanced compared to other cases.",
              f"min(mode 0, mode 3) = {f(min(lv['0'], lv['3']), 5)} vs max(modes 1, 2, 4) = "
              f"{f(max(lv['1'], lv['2'], lv['4']), 5)} "
              f"({f(100 * (min(lv['0'], lv['3']) / max(lv['1'], lv['2'], lv['4']) - 1), 2)}%)",
              "agrees" if good else "disagrees"),
        Claim("Moreover, choosing the regions also affects the lifetime.",
              f"random instead of chosen regions, paired by run: mode 3 − mode 0 = {f(d30, 3)} ± {f(h30, 2)} "
              f"({f(100 * d30 / lv['0'], 2)}%), mode 2 − mode 1 = {f(d21, 3)} ± {f(h21, 2)} "
              f"({f(100 * d21 / lv['1'], 2)}%)",
              "agrees (a significant effect)" if sig30 or sig21 else "disagrees: no significant effect"),
    ]
    claims.append(Claim(
        "It shows that the emergency center's decisions have crucial results on the lifetime rather than the "
        "throughput.",
        "per run, mode 0 against each of modes 1–3 (the centre's choices replaced by random ones): the change of "
        "network lifetime (all episodes) and of sum throughput (last 10 episodes), each as a share of mode 0's",
        "not judged"))
    keyed(claims, 'part2_mode0_longest_life', 'part2_modes03_live_longer', 'part2_regions_affect_life',
          'part2_decisions_lifetime')
    out.append(figure_section(rep, "part2_network_lifetime", setting + " Network lifetime = the relay's lifetime "
                       "(docs/model.md#metrics).", claims, "fig:Mode_lifetime"))

    cv = everything["consumption_rate"]
    ours = ranking(cv, reverse=False)
    claims = [
        Claim("the proposed method (case 0) has the least significant energy consumption rates for all the UAVs "
              "in the network. Case 3 with the random regions and the allocated UAVs follows case 0. Case 1 … is "
              "in the third rank and case 2 … is the fourth one. Case 4 … has the most energy consumption rate.",
              "mean over UAVs, runs and episodes (J/slot): " + ", ".join(f"mode {m} {f(cv[m], 4)}" for m in labels)
              + f"; least to most: {' < '.join(ours)} (paper: {' < '.join(PAPER_MODE_ORDER_CONSUMPTION)}); modes "
              f"0–3 lie within {f(100 * (max(cv[m] for m in '0123') / min(cv[m] for m in '0123') - 1), 2)}% "
              "of each other",
              "agrees" if tuple(ours) == PAPER_MODE_ORDER_CONSUMPTION else
              "disagrees" + (" on the order of modes 0–3; mode 4 is the most, as in the paper"
                             if ours[-1] == "4" else "")),
    ]
    keyed(claims, 'part2_consumption_order')
    out.append(figure_section(rep, "part2_consumption_rate", setting + " Consumption rate: mean over the 5 UAVs.",
                       claims, "fig:Modes_energyconsump"))
    return "\n".join(out), {"part2_throughput_ranking": rank, "part2_consumption_order": ours,
                            "part2_mode0_longest_lifetime_episodes": zero_best,
                            "part2_throughput_last": thr, "part2_lifetime_mean": lv}


def beyond_section(rep) -> tuple[str, dict]:
    s = rep.scenario
    reached = rep.best.array("0", "reached")
    settled = rep.best.array("0", "settled")
    gap = rep.best.array("0", "gap")
    share = reached.mean(axis=2)
    full = share.mean(axis=0) == 1.0  # every UAV of every run
    settled_from = (len(full) - int(np.argmin(full[::-1]))) if not full.all() else 0  # start of the final run of Trues
    c = change(gap.mean(axis=2))
    setting = setting_text(rep, "mode 0 (proposed)", short=True)
    out = ["## Beyond the paper: do the UAVs find the best cell?", "",
           f"Setting (the Part-1 run): {setting_text(rep, 'mode 0 (proposed)')}", "",
           "At the end of every episode each UAV's greedy policy (its Q-table's best action, ties to the lowest "
           "action index) is followed from its post-allocation start cell until it says Stay or revisits a cell "
           "(at most S = states steps). It *reaches the best cell* if it stays at a cell whose rate equals the "
           "maximum of its region's rate map (brute force over all S cells; for the relay, with the episode's "
           "fading draw; ties within 10⁻¹² relative count). A policy that cycles never rests and does not reach "
           "it. The *throughput gap* of UAV i in an episode is 1 − Σ_t r_i(t) / (T · max_s r_i(s)): the share of "
           "the best-cell bound it missed by moving, exploring (ε stays 0.1), starting elsewhere or dying.", ""]
    conclusion = ("The simulation results show that after a certain amount of iterations and episodes, the UAVs "
                  "converge to the optimal state with a fewer number of actions. (Conclusion)")
    last_all = float(share[:, -1].mean())
    claims = [Claim(conclusion,
                    f"share of UAVs whose greedy policy reaches the best cell: episode 1 "
                    f"{f(100 * share[:, 0].mean(), 3)}%, episode {s.episodes} {f(100 * last_all, 3)}% (mean over "
                    "runs); every UAV of every run reaches it from episode "
                    + (f"{settled_from + 1} on" if full[-1] else "— not in the last episode") +
                    "; policies that end in a cycle in the last episode: "
                    f"{f(100 * (1 - settled[:, -1]).mean(), 3)}%",
                    "agrees" if last_all == 1 else "partly" if share[:, -1].mean() > share[:, 0].mean()
                    else "disagrees")]
    keyed(claims, 'beyond_greedy_at_best_cell')
    out.append(figure_section(rep, "beyond_best_cell_share", setting, claims, "Conclusion"))
    claims = [Claim("they converge faster to the best or optimal location for maximizing the individual "
                    "throughput. (fig:sumutility)",
                    f"throughput gap, mean over UAVs: episodes 1–{c['k']} {f(100 * c['first'], 3)}% → last "
                    f"{c['k']} {f(100 * c['last'], 3)}% (paired change {pm(c, 2, 100)} points, {direction(c)})",
                    "agrees" if c["down"] else "disagrees: the gap does not shrink")]
    keyed(claims, 'beyond_gap_shrinks')
    out.append(figure_section(rep, "beyond_best_cell_gap", setting, claims, "fig:sumutility"))
    return "\n".join(out), {"best_cell_share_first": float(share[:, 0].mean()), "best_cell_share_last": last_all,
                            "gap_first": c["first"], "gap_last": c["last"]}
