"""``uavsim benchmark``: its options, and the command itself."""

from __future__ import annotations

import sys
from pathlib import Path

from uavsim.plugin.errors import ScenarioError

CMDLINE = "<command line>"
#: What the command writes into ``--out``.
OUTPUTS = ("table.csv", "table.md", "tasks.md", "benchmark.png", "timings.csv", "timings.md")
#: The scenarios ``--gaps`` measures when it names none (in the scenarios folder).
GAP_SCENARIOS = ("default.toml", "part1.toml", "dynamic-moving-receiver.toml", "dynamic-relay-failure.toml",
                 "dynamic-wildfire.toml")


def add_arguments(p, integer) -> None:
    p.add_argument("--quick", action="store_true",
                   help="a short smoke run: 3 training seeds, 1 held-out seed each, 20 training "
                        "episodes, 2 evaluation episodes, 4,000 PPO agent-steps (not numbers to quote)")
    p.add_argument("--out", default="benchmark", help="output folder (default: ./benchmark)")
    p.add_argument("--seeds", type=integer, default=None, metavar="K",
                   help="training seeds per learner and task, at least 2 (default 5; --quick: 3)")
    p.add_argument("--tasks", default=None, metavar="NAMES",
                   help="comma-separated tasks (default: all: short-horizon, short-mission, random-nodes, "
                        "moving-receiver, small-team)")
    p.add_argument("--scenarios", default=None, metavar="DIR",
                   help="the folder of the benchmark-*.toml task files (default: ./scenarios, else the checkout's)")
    p.add_argument("--gaps", nargs="*", default=None, metavar="SCENARIO",
                   help="instead: mode 0's gap to the oracle (mean and 95%% interval over the runs) on each scenario "
                        "(default: the default, Part-1 and dynamic scenarios and the benchmark's tasks)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def command_line(args) -> str:
    """The command as the docs show it beside the table: the options that change the numbers."""
    parts = ["uavsim benchmark"]
    if args.quick:
        parts.append("--quick")
    if args.seeds is not None:
        parts.append(f"--seeds {args.seeds}")
    if args.tasks is not None:
        parts.append(f"--tasks {args.tasks}")
    return " ".join(parts)


def _say(quiet: bool):
    return None if quiet else (lambda line: print(f"  {line}", file=sys.stderr, flush=True))


def main(args) -> int:
    from uavsim.benchmark.run import QUICK, Budget
    from uavsim.benchmark.tasks import scenarios_folder, select

    if args.gaps is not None:
        given = [name for name, on in (("--quick", args.quick), ("--seeds", args.seeds is not None),
                                       ("--tasks", args.tasks is not None)) if on]
        if given:
            raise ScenarioError(CMDLINE, given[0], "does not apply to --gaps (mode 0 on each scenario as it is)")
    if args.seeds is not None and args.seeds < 2:
        raise ScenarioError(CMDLINE, "--seeds", f"must be >= 2 (a 95% interval needs two seeds), got {args.seeds}")
    try:
        tasks = select(args.tasks)
    except ValueError as exc:
        raise ScenarioError(CMDLINE, "--tasks", str(exc)) from None
    folder = scenarios_folder(args.scenarios)
    if args.gaps is not None:
        return _gaps(args, folder)
    for t in tasks:
        if not (folder / t.file).is_file():
            raise ScenarioError(str(folder / t.file), "file", "the benchmark's task file is missing (see --scenarios)")
    base = QUICK if args.quick else Budget()
    budget = base if args.seeds is None else Budget(**{**base.__dict__, "seeds": args.seeds})
    out = Path(args.out)
    from uavsim.io.checkpoint import prepare_out

    prepare_out(out, OUTPUTS)  # a file, a link or a folder where one goes: refused before the first run
    from uavsim.benchmark import output
    from uavsim.benchmark.run import run_benchmark

    from uavsim.paper.bench import host_reference

    before = host_reference()
    cells = run_benchmark(tasks, folder, budget, out, progress=_say(args.quiet))
    reference = (before + host_reference()) / 2
    command = command_line(args)
    from uavsim.benchmark.run import horizon

    output.write_table(out, cells)
    output.write_tasks(out, tasks, {t.name: horizon(folder / t.file) for t in tasks}, budget)
    output.write_timings(out, cells)
    output.write_timings_markdown(out, cells, tasks, reference)
    output.write_markdown(out, cells, tasks, command, budget)
    output.write_figure(out, cells, tasks)
    print(output.markdown(cells, tasks, command, budget), end="")
    print(f"wrote table.csv, table.md, tasks.md, benchmark.png, and the wall times timings.csv and timings.md, to {out}")
    return 0


def _gaps(args, folder: Path) -> int:
    import time

    from uavsim.benchmark.run import gap
    from uavsim.benchmark.tasks import TASKS
    from uavsim.paper.bench import host_reference

    paths = [Path(p) for p in args.gaps] or [folder / n for n in GAP_SCENARIOS] + [folder / t.file for t in TASKS]
    for p in paths:
        if not p.is_file():
            raise ScenarioError(str(p), "file", "no such scenario file")
    print("mode 0 against the oracle (every UAV at its region's best cell in every slot): mean over the runs of each "
          "run's mean per episode, ± the 95% interval over the runs")
    rows = [("scenario", "runs x episodes x slots", "mode 0", "oracle", "oracle - mode 0", "mode 0 / oracle")]
    before, start = host_reference(), time.perf_counter()
    for p in paths:
        g = gap(p)
        rows.append((p.name, f"{g['runs']} x {g['episodes']} x {g['steps']}", f"{g['mode0']:,.1f}",
                     f"{g['oracle']:,.1f}", f"{g['gap']:,.2f} ± {g['half']:,.2f}", f"{g['share']:.2f}%"))
        if not args.quiet:
            print(f"  {p.name} done", file=sys.stderr, flush=True)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  " + "   ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
    seconds = time.perf_counter() - start
    print(f"{seconds:.1f} s; host reference: {(before + host_reference()) / 2:.3f} s for a pure-Python loop of 10^6 "
          "additions (before and after)")
    return 0
