"""The ``uavsim`` command: simulate, compare modes, sweep, check scenarios and plugins, redraw, reproduce the paper.

Bad input ends with one line on stderr naming the file, key and reason, and
exit code 2, before any simulation starts.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

# numba highlights its error messages with colorama where colorama is installed: building one (numba does at
# import of some of its modules) registers colorama's exit handler, which writes an ANSI reset to a terminal
# after the command's last line. Numba reads this when it is first imported, below.
os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")

from uavsim.engine import interrupt
from uavsim.api import WorkerDied, check_budget, dry_run, open_session, run_into
from uavsim.extras import MissingExtra, require
from uavsim.io.atomic import OutputError
from uavsim.io.checkpoint import AlreadyComplete, LockLost
from uavsim.plugin.errors import PluginError, PluginFault, ScenarioError, StrategyError
from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.io.results import ResultError
from uavsim.plugin.protocol import EXTENSION_POINTS
from uavsim.scenario.options import RunOptions
from uavsim.scenario.schema import parse_value

EXIT_USAGE = 2
#: The commands that keep finished work and continue it with ``--resume``.
RESUMABLE = ("run", "compare", "sweep")


def _integer(text: str) -> int:
    """An integer option; a thousand-digit number is refused without quoting it back."""
    text = text.strip()
    if len(text) > 24:
        raise argparse.ArgumentTypeError(f"expected an integer, got {len(text)} characters")
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _size(text: str) -> int:
    from uavsim.scenario.budget import parse_size

    try:
        return parse_size(text)
    except (ValueError, IndexError):
        raise argparse.ArgumentTypeError(f"expected a size such as 4G, 512M or bytes, got {text[:30]!r}") from None


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded default scenario)")
    p.add_argument("--runs", type=_integer, help="independent runs")
    p.add_argument("--episodes", type=_integer, help="episodes per run")
    p.add_argument("--steps", type=_integer, help="slots per episode")
    p.add_argument("--grid", type=_integer, help="grid side G (G x G cells)")
    p.add_argument("--regions", type=_integer, help="number of regions M (a perfect square)")
    p.add_argument("--uavs", type=_integer, help="number of UAVs N")
    p.add_argument("--seed", type=_integer, help="the scenario's seed")
    p.add_argument("--max-memory", type=_size, default=None, metavar="SIZE",
                   help="refuse a command estimated to need more memory (default: 75%% of the machine's RAM)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set any scenario key, e.g. --set learning.alpha=0.2 (repeatable)")
    p.add_argument("-p", dest="plugins", action="append", default=[], metavar="MODULE",
                   help="import MODULE and register it as a plugin (repeatable)")
    p.add_argument("--out", default="out", help="output folder (default: ./out)")
    p.add_argument("--batch", type=_integer, default=None, help="most runs per SimPy loop (default: all; never changes results)")
    p.add_argument("--jobs", type=_integer, default=1, help="worker processes sharing the runs (default 1; never changes results)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run into the same --out without redoing finished runs")
    p.add_argument("--trace", action="store_true",
                   help="also write trace.csv: every UAV in every slot (large; needs --jobs 1)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the units on this Dask scheduler's workers (see `uavsim sweep`)")
    from uavsim.sweep.cli import add_tls_arguments

    add_tls_arguments(p)
    p.add_argument("--format", choices=("csv", "parquet"), default="csv",
                   help="episodes.csv (default) or episodes.parquet")


class VersionAction(argparse.Action):
    """``--version``: the provenance every manifest records (computed only when asked)."""

    def __call__(self, parser, namespace, values, option_string=None):
        from uavsim.io.provenance import describe

        print("\n".join(describe()))
        parser.exit(0)


class _Parser(argparse.ArgumentParser):
    """Bad options end like any bad input: one line naming the option, exit code 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"uavsim: error: <command line>: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavsim", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action=VersionAction, nargs=0,
                        help="show uavsim's version, checkout, dependency versions and CPU, and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run one scenario and write episodes.csv and manifest.json")
    _common(run)
    run.add_argument("--mode", type=_integer, help="strategy preset: 0..4 (docs/model.md#modes), 5 (a trained "
                     "policy), or one a plugin adds; see uavsim plugins")
    run.add_argument("--positions", action="store_true",
                     help="also write positions.npz: every UAV's cell and role every K slots, for `uavsim animate`")
    run.add_argument("--every", type=_integer, default=None, metavar="K",
                     help="with --positions: record every K slots (default 10)")
    cmp_ = sub.add_parser("compare", help="run several modes on the same topology and seed, with figures")
    _common(cmp_)
    cmp_.add_argument("--modes", default="0,1,2,3,4", help="comma-separated modes (default: 0,1,2,3,4)")
    bch = sub.add_parser("bench", help="time the paper's Table on this machine")
    bch.add_argument("--quick", action="store_true", help="2 runs x 4 episodes per column instead of 20 x 40 (--uavs: 2 episodes instead of 10; --env: 2,000 slots instead of 20,000)")
    bch.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    bch.add_argument("--no-scaling", action="store_true", help="skip the 10x steps/runs/UAVs scaling check")
    bch.add_argument("--jobs", type=_integer, default=1, help="share the work among J processes (default 1: all in one)")
    # --uavs, --env and --sweep each time something else instead of the Table: one at a time.
    what = bch.add_mutually_exclusive_group()
    what.add_argument("--uavs", action="store_true",
                      help="instead: cost against fleet size (5 to 1,000 UAVs, 320x320 grid, 1,024 regions; then "
                           "1,000 to 10,000 UAVs with one 10x10-cell region each)")
    bch.add_argument("--full", action="store_true",
                     help="with --uavs: the large fleets up to 100,000 UAVs (20,000, 50,000, 100,000 as well)")
    bch.add_argument("--out", help="with --uavs: write the log-log figures of time against fleet size here")
    what.add_argument("--env", action="store_true",
                      help="instead: microseconds per uavsim.env step (one slot) for 5 and 50 UAVs, and per agent-step of the vector env (1, 16, 64 runs), of gymnasium.make_vec on it and of SuperSuit's concatenation")
    what.add_argument("--sweep", action="store_true",
                      help="instead: uavsim sweep's overhead per unit and its speed-up on 2 workers against 1")
    swp = sub.add_parser("sweep", help="many points x modes x runs on Dask distributed, into a Parquet dataset")
    from uavsim.sweep.cli import add_arguments as sweep_arguments

    sweep_arguments(swp, _integer, _size)
    plg = sub.add_parser("plugins", help="list every registered strategy and mode")
    plg.add_argument("-p", dest="plugins", action="append", default=[], metavar="MODULE",
                     help="import MODULE and register it as a plugin, to list it too (repeatable)")
    sch = sub.add_parser("schema", help="write the scenario file's JSON Schema, for editors (taplo, VS Code)")
    sch.add_argument("--out", default=None, metavar="FILE", help="write it to FILE (default: standard output)")
    sch.add_argument("-p", dest="plugins", action="append", default=[], metavar="MODULE",
                     help="import MODULE and register it as a plugin, to include its parameters (repeatable)")
    val = sub.add_parser("validate", help="check a scenario, its overrides and plugin names without simulating")
    val.add_argument("scenario", nargs="?", help="scenario TOML file (default: the embedded default scenario)")
    for opt in ("--runs", "--episodes", "--steps", "--grid", "--regions", "--uavs", "--seed", "--mode"):
        val.add_argument(opt, type=_integer, help="as for run")
    val.add_argument("--max-memory", type=_size, default=None, metavar="SIZE", help="as for run")
    val.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as for run (repeatable)")
    val.add_argument("-p", dest="plugins", action="append", default=[], metavar="MODULE", help="as for run")
    plt_ = sub.add_parser("plot", help="redraw every figure of a run or compare folder from its files")
    from uavsim.viz.redraw import add_arguments as plot_arguments

    plot_arguments(plt_)
    ani = sub.add_parser("animate", help="one run of an output folder as a GIF or MP4 (needs run --positions)")
    from uavsim.viz.animate import add_arguments as animate_arguments

    animate_arguments(ani)
    rep = sub.add_parser("reproduce", help="the paper's Table and figures, and report.md comparing them with the paper")
    from uavsim.paper.reproduce import add_arguments as reproduce_arguments

    reproduce_arguments(rep)
    bmk = sub.add_parser("benchmark", help="learners x tasks with headroom, scored on held-out seeds against the "
                         "best-cell oracle: table.csv, table.md, benchmark.png")
    from uavsim.benchmark.cli import add_arguments as benchmark_arguments

    benchmark_arguments(bmk, _integer)
    return parser


def _sets(items) -> dict:
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if any(c in item for c in "\r\n"):
            raise ScenarioError("<command line>", "--set", "a value must be on one line")
        if not eq or not key.strip():
            raise ScenarioError("<command line>", "--set", f"expected KEY=VALUE, got {item[:60]!r}")
        if not all(part.strip() for part in key.split(".")):
            raise ScenarioError("<command line>", "--set", f"{key.strip()[:60]!r} is not a dotted key like world.grid")
        out[key.strip()] = parse_value(value.strip(), key.strip())
    return out


def _progress(total: int, quiet: bool):
    from tqdm import tqdm

    bar = tqdm(total=total, unit="episode", disable=quiet or not sys.stderr.isatty(), leave=False)
    return bar, bar.update


def _modes(text: str) -> list[int]:
    try:
        requested = [int(m) for m in text.split(",") if m.strip()]
    except ValueError:
        raise ScenarioError("<command line>", "--modes", f"expected comma-separated integers, got {text!r}")
    if not requested or len(set(requested)) != len(requested):
        raise ScenarioError("<command line>", "--modes", f"expected distinct modes, got {text!r}")
    return requested


def _cmd_simulate(args, is_compare: bool) -> int:
    """``uavsim run`` and ``uavsim compare``: :func:`uavsim.api.run_into` with the command line's options."""
    sets = _sets(args.set)
    requested = _modes(args.modes) if is_compare else None
    sess = open_session(args.scenario, RunOptions.from_args(args, mode=None if is_compare else args.mode, sets=sets),
                        args.plugins, modes=requested)
    s = sess.scenario
    every = _positions_every(args)
    from uavsim.sweep.cli import tls_files
    from uavsim.sweep.cluster import dask_config_error, run_on, scheduler_address

    if args.scheduler is not None:
        require("--scheduler", ("dask", "distributed"), config_error=dask_config_error)
    scheduler = scheduler_address(args.scheduler, tls_files(args), environment=False)
    cluster = run_on(scheduler) if scheduler else None
    bar, tick = _progress(s.runs * s.episodes * len(requested or [s.mode]), args.quiet)
    try:
        res = run_into(args.out, session=sess, modes=requested, batch_size=args.batch, jobs=args.jobs,
                       resume=args.resume, trace=args.trace, positions=every, format=args.format,
                       cluster=cluster, max_memory=args.max_memory, progress=tick)
    finally:
        bar.close()
    if not args.quiet:
        print(f"wrote {', '.join(res.outputs)} and manifest.json to {Path(args.out)} ({res.wall_s:.1f} s)")
        from uavsim.viz.meantable import mean_table

        bound, per_slot = None, False
        if is_compare:  # each mode against every UAV at its best cell (uavsim.paper.bestcell), on stdout only
            from uavsim.paper.bestcell import best_cell_bound, maps_hold_through_episodes

            bound, per_slot = best_cell_bound(sess, requested), not maps_hold_through_episodes(sess.scenario)
        print(mean_table(res, bound=bound, per_slot=per_slot))
    return 0


def _positions_every(args) -> int | None:
    """``K`` of ``run --positions --every K``, or None without ``--positions``."""
    positions, every = getattr(args, "positions", False), getattr(args, "every", None)
    if every is not None and not positions:
        raise ScenarioError("<command line>", "--every", "needs --positions")
    if not positions:
        return None
    if every is not None and every < 1:
        raise ScenarioError("<command line>", "--every", f"must be >= 1, got {every}")
    return every or 10


def _cmd_validate(args) -> int:
    """Everything ``run`` checks before it simulates, then the strategies through one allocation and one
    slot (:func:`uavsim.api.dry_run`); one ``ok:`` line on success. A strategy at fault is refused like bad
    input: exit 2 (``run`` exits 1 when it stops on one)."""
    sess = open_session(args.scenario, RunOptions.from_args(args, sets=_sets(args.set)), args.plugins)
    check_budget(sess, max_memory=args.max_memory)
    try:
        dry_run(sess)
    except StrategyError as exc:
        print(f"uavsim: strategy error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    s = sess.scenario
    (l1, l2), (mx, my) = s.world.grid, s.world.regions
    preset = sess.registry.modes[s.mode]
    custom = any(name not in (None, preset[p]) for p, name in s.strategies.items())
    extra = (f", {len(s.events)} event{'s' * (len(s.events) != 1)}" if s.events else "") + \
        (f", disaster {s.disaster.model}" if s.disaster.model else "")
    print(f"ok: {sess.source} (mode {s.mode}{' with custom strategies' if custom else ''}: "
          f"{s.uav.count} UAVs, {l1}x{l2} grid, {mx * my} regions, "
          f"{s.episodes} episodes x {s.steps} steps, {s.runs} runs{extra})")
    return 0


def _cmd_schema(args) -> int:
    """The JSON Schema of a scenario file (:mod:`uavsim.scenario.json_schema`), with the plugins' declarations."""
    import json

    from uavsim.io.atomic import atomic_write_text
    from uavsim.scenario.json_schema import scenario_json_schema

    text = json.dumps(scenario_json_schema(build_registry(make_plugin_manager(args.plugins))), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        atomic_write_text(args.out, text)
    return 0


def _cmd_plugins(args) -> int:
    pm = make_plugin_manager(args.plugins)
    reg = build_registry(pm)
    rows = [("extension point", "name", "plugin", "description")]
    rows += [(s.point, s.name, s.plugin, s.description) for s in reg]
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    for r in rows:
        print("  ".join(r[i].ljust(widths[i]) for i in range(3)) + "  " + r[3])
    print()
    print("parameters ([plugin.NAME] tables; those marked 'also [learning]' may be given there too):")
    declared = reg.parameters.owners
    owners = [(f"{st.point} {st.name}", st.name) for st in reg]
    owners += [(f"disaster {name}", name) for name in sorted(reg.disasters)]
    named = {name for _, name in owners}
    owners += [(f"plugin {name}", name) for name in sorted(declared) if name not in named]
    for title, name in owners:
        keys = declared.get(name, {})
        print(f"  {title}:" + ("" if keys else " none"))
        for key_name, key in keys.items():
            where = ", ".join(x for x in (f"default {key.default!r}" + (f" {key.unit}" if key.unit else ""),
                                          f"in {key.range_text()}" if key.range_text() else "",
                                          "also [learning]" if key.shared == "learning" else "") if x)
            print(f"    plugin.{name}.{key_name}  {key.kind}, {where}: {key.doc}")
    print()
    print("modes:")
    for m in sorted(reg.modes):
        preset = reg.modes[m]
        print(f"  {m}  ({reg.mode_plugin[m]}): " + ", ".join(f"{p}={preset[p]}" for p in EXTENSION_POINTS))
    return 0


def _cmd_bench(args) -> int:
    import json

    from uavsim.paper.bench import bench, format_table

    def show(col):
        if not args.json:
            print(f"  column {col['column']:>2}: {col['grid']}x{col['grid']}, {col['regions']} regions, "
                  f"{col['steps']} steps: {col['wall_s']:.2f} s", file=sys.stderr)

    if args.jobs < 1:
        raise ScenarioError("<command line>", "--jobs", f"must be >= 1, got {args.jobs}")
    if args.uavs:
        return _cmd_bench_uavs(args)
    if args.env:
        from uavsim.paper.bench import env_bench, format_env

        result = env_bench(quick=args.quick)
        print(json.dumps(result, indent=2) if args.json else format_env(result))
        return 0
    if args.sweep:
        from uavsim.sweep.cluster import dask_config_error

        require("uavsim bench --sweep", config_error=dask_config_error)
        from uavsim.paper.sweepbench import format_sweep, sweep_bench

        result = sweep_bench(quick=args.quick, progress=None if args.json else
                             (lambda line: print(f"  {line}", file=sys.stderr)))
        print(json.dumps(result, indent=2) if args.json else format_sweep(result))
        return 0
    result = bench(quick=args.quick, progress=show, with_scaling=not args.no_scaling, jobs=args.jobs)
    print(json.dumps(result, indent=2) if args.json else format_table(result))
    return 0


def _cmd_bench_uavs(args) -> int:
    import json

    from uavsim.paper.bench import host_reference
    from uavsim.paper.fleetscale import (FULL, LARGE, allocation_figure, format_large_table, format_uav_table,
                                         scaling_figure, uav_scaling)

    def show(row):
        if not args.json:
            print(f"  {row['uavs']} UAVs (round {row['rounds']}): {row['wall_s']:.2f} s, peak RSS "
                  f"{row['peak_rss_mb']:.0f} MB", file=sys.stderr)

    reference = host_reference()
    rows = uav_scaling(quick=args.quick, progress=show)
    large = uav_scaling(FULL if args.full else LARGE, quick=args.quick, progress=show, large=True)
    result = {"uav_scaling": rows, "large_fleets": large, "host_reference_s": (reference + host_reference()) / 2}
    if args.out:
        result["figure"] = [str(Path(args.out) / f) for f in scaling_figure(rows, args.out)
                            + allocation_figure(large, args.out)]
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_uav_table(rows))
        print()
        print(format_large_table(large))
        print(f"host reference: {result['host_reference_s']:.3f} s for a pure-Python loop of 1M additions "
              "(before and after; the host's speed varies)")
        if args.out:
            print("figure: " + ", ".join(result["figure"]))
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    resumable = args.command in RESUMABLE
    kept = "; finished runs are kept: continue with --resume" if resumable else ""
    interrupt.install(resumable)  # Ctrl-C and SIGTERM unwind at safe points: no half-written file stays
    try:
        if args.command == "plugins":
            return _cmd_plugins(args)
        if args.command == "schema":
            return _cmd_schema(args)
        if args.command == "bench":
            return _cmd_bench(args)
        if args.command == "validate":
            return _cmd_validate(args)
        if args.command == "sweep":
            from uavsim.sweep.cli import main as sweep_main

            return sweep_main(args, _sets(args.set), None if args.modes is None else _modes(args.modes))
        if args.command == "plot":
            from uavsim.viz.redraw import main as plot_main

            return plot_main(args)
        if args.command == "animate":
            from uavsim.viz.animate import main as animate_main

            return animate_main(args)
        if args.command == "reproduce":
            from uavsim.paper.reproduce import main as reproduce_main

            return reproduce_main(args)
        if args.command == "benchmark":
            from uavsim.benchmark.cli import main as benchmark_main

            return benchmark_main(args)
        return _cmd_simulate(args, args.command == "compare")
    except AlreadyComplete as exc:  # --resume of a finished command: success, as make would say
        print(exc)
        return 0
    except PluginFault as exc:  # the plugin's code is wrong, not the input
        print(f"uavsim: error: {exc}", file=sys.stderr)
        return 1
    except (ScenarioError, PluginError, MissingExtra) as exc:
        print(f"uavsim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except StrategyError as exc:  # a plugin misbehaved mid-run: not the user's input
        print(f"uavsim: strategy error: {exc}", file=sys.stderr)
        return 1
    except LockLost as exc:  # another writer may be in the folder: no advice to resume into it now
        print(f"uavsim: error: {exc}", file=sys.stderr)
        return 1
    except (ResultError, WorkerDied) as exc:  # a fault at run time: finished runs are kept
        print(f"uavsim: error: {exc}{kept}", file=sys.stderr)
        return 1
    except OutputError as exc:  # full disk, read-only file system, permissions: the manifest stays valid
        print(f"uavsim: error: {exc.path}: cannot write ({exc.strerror})" +
              ("; manifest.json lists the finished runs: fix this and continue with --resume" if resumable else
               "; no half-written file was left"), file=sys.stderr)
        return 1
    except BrokenPipeError:  # e.g. `uavsim plugins | head`
        sys.stderr.close()
        return 0
    except MemoryError:
        hint = "; lower runs, steps, uav.count or the grid, or --max-memory" if resumable else ""
        print(f"uavsim: error: out of memory{hint}{kept}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: one line, not a traceback (UAVSIM_DEBUG=1 shows it)
        if os.environ.get("UAVSIM_DEBUG"):
            raise
        text = str(exc).strip().splitlines()
        print(f"uavsim: internal error: {type(exc).__name__}: {text[0][:300] if text else ''} (a bug: please report "
              f"it; UAVSIM_DEBUG=1 shows the traceback){kept}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        interrupt.reported()
        print(interrupt.message(), file=sys.stderr)  # --resume only where the command has it
        return interrupt.exit_code()


if __name__ == "__main__":
    sys.exit(main())
