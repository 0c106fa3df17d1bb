"""The ``uavsim`` command: run, compare, plugins.

Bad input ends with one line on stderr naming the file, key and reason, and
exit code 2, before any simulation starts.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from uavsim.engine import interrupt
from uavsim.version import __version__
from uavsim.api import WorkerDied, compare, manifest, open_session, overrides_from, simulate
from uavsim.engine.emergency_centre import StrategyError
from uavsim.io.atomic import OutputError
from uavsim.plugin.manager import PluginError, PluginFault, build_registry, make_plugin_manager
from uavsim.io.results import ResultError
from uavsim.plugin.registry import EXTENSION_POINTS
from uavsim.scenario.schema import ScenarioError, parse_value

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


class _Parser(argparse.ArgumentParser):
    """Bad options end like any bad input: one line naming the option, exit code 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"uavsim: error: <command line>: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavsim", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"uavsim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run one scenario and write episodes.csv and manifest.json")
    _common(run)
    run.add_argument("--mode", type=_integer, help="strategy preset: 0..4 (SPEC 7), 5 (a trained policy), or one a plugin adds; see uavsim plugins")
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
    bch.add_argument("--uavs", action="store_true",
                     help="instead: cost against fleet size (5 to 1,000 UAVs, 320x320 grid, 1,024 regions)")
    bch.add_argument("--out", help="with --uavs: write the log-log figure of time against fleet size here")
    bch.add_argument("--env", action="store_true",
                     help="instead: microseconds per uavsim.env step (one slot) for 5 and 50 UAVs")
    bch.add_argument("--sweep", action="store_true",
                     help="instead: uavsim sweep's overhead per unit and its speed-up on 2 workers against 1")
    swp = sub.add_parser("sweep", help="many points x modes x runs on Dask distributed, into a Parquet dataset")
    from uavsim.sweep.cli import add_arguments as sweep_arguments

    sweep_arguments(swp, _integer, _size)
    plg = sub.add_parser("plugins", help="list every registered strategy and mode")
    plg.add_argument("-p", dest="plugins", action="append", default=[], metavar="MODULE")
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
    sets = _sets(args.set)
    mode = None if is_compare else args.mode
    requested = None
    if is_compare:
        requested = _modes(args.modes)
    sess = open_session(args.scenario, overrides_from(args.runs, args.episodes, args.steps, args.grid,
                                                      args.regions, args.uavs, args.seed, mode, sets),
                        args.plugins, modes=requested)
    s = sess.scenario
    out = Path(args.out)
    for name in ("batch", "jobs"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ScenarioError("<command line>", f"--{name}", f"must be >= 1, got {value}")
    modes = requested if is_compare else [s["mode"]]
    if args.trace and args.resume:
        raise ScenarioError("<command line>", "--trace", "cannot be resumed: run again without --resume")
    if args.trace and args.jobs != 1:
        raise ScenarioError("<command line>", "--trace", "needs --jobs 1 (the trace is written by this process)")
    if args.scheduler and (args.trace or _positions_every(args) is not None):
        raise ScenarioError("<command line>", "--trace" if args.trace else "--positions",
                            "is recorded by this process's plugins: not with --scheduler")
    _budget(sess, args, len(modes), out)
    from uavsim.sweep.cli import tls_files
    from uavsim.sweep.cluster import scheduler_address

    scheduler = scheduler_address(args.scheduler, tls_files(args), environment=False)
    if scheduler:  # a scheduler out of reach, or workers unlike this process: refused before --out is made
        from uavsim.sweep.cluster import connect

        with connect(scheduler, plugins=sess.plugins):
            pass
    command = "compare" if is_compare else "run"
    from uavsim.io.checkpoint import Checkpoint
    from uavsim.viz.figures import COMPARE_FIGURES, TIMELINE

    identity = {"command": command, "modes": modes, "scenario": s}
    every = _positions_every(args)
    if every is not None:
        identity["positions"] = every  # only then: without --positions the manifest is as before
    stems = [TIMELINE, *(stem for stem, _ in COMPARE_FIGURES.values())]
    names = ["episodes.csv", "episodes.parquet", "events.csv", "allocations.csv", "trace.csv", "positions.npz",
             *(f"{stem}.{ext}" for stem in stems for ext in ("png", "pdf", "csv"))]
    checkpoint = Checkpoint(out, identity, {"uavsim_version": __version__, "command": command,
                                            "source": sess.source, "seed": s["seed"], "scenario": s},
                            resume=args.resume, outputs=names)
    trace = None
    if args.trace:
        from uavsim.record.trace import SlotTrace

        trace = SlotTrace(out / "trace.csv")
        sess.pm.register(trace, name="uavsim.record.trace")
    if every is not None:
        from uavsim.record.positions import PositionRecord

        sess.pm.register(PositionRecord(out, every), name="uavsim.record.positions")
    done = sum(len(r) for r in checkpoint.done_runs().values())
    bar, tick = _progress(s["runs"] * s["episodes"] * len(modes), args.quiet)
    bar.update(done * s["episodes"])
    import contextlib

    try:
        with contextlib.ExitStack() as stack:
            jobs, executor = args.jobs, None
            if scheduler:  # the units on a Dask cluster's workers, cut for all of them
                from uavsim.sweep import cluster

                client = stack.enter_context(cluster.connect(scheduler, plugins=sess.plugins))
                jobs, executor = max(jobs, cluster.size(client)["workers"]), cluster.executor(client, sess)
            if is_compare:
                res = compare(session=sess, modes=modes, progress=tick, batch_size=args.batch, jobs=jobs,
                              checkpoint=checkpoint, executor=executor)
            else:
                res = simulate(session=sess, progress=tick, batch_size=args.batch, jobs=jobs,
                               checkpoint=checkpoint, executor=executor)
    except BaseException:
        if trace is not None:
            trace.abort()
        raise
    finally:
        bar.close()
    interrupt.check()  # a stop asked for during the last unit: keep the finished runs, write nothing more
    outputs = [f"episodes.{args.format}"]
    if trace is not None:
        trace.close()
        outputs.append("trace.csv")
    if args.format == "parquet":
        res.save_parquet(out / "episodes.parquet")
    else:
        res.save_csv(out / "episodes.csv")
    res.save_table(out / "events.csv", "events")
    res.save_table(out / "allocations.csv", "allocations")
    outputs += ["events.csv", "allocations.csv"]
    for written in sess.pm.hook.uavsim_write_outputs(out=out, results=res, scenario=s):  # observers' own files
        outputs += list(written or [])
    from uavsim.viz.figures import compare_figures, timeline_figure

    if is_compare:
        outputs += compare_figures(res, out)  # PNG and PDF, as reproduce writes them
    outputs += timeline_figure(res, out, ("png", "pdf") if is_compare else ("png",))
    final = manifest(res, True, outputs, command)
    final["resumed"] = bool(args.resume)
    checkpoint.close(final)
    interrupt.finished()  # complete: a late signal no longer ends the process with 128 + n
    if not args.quiet:
        print(f"wrote {', '.join(outputs)} and manifest.json to {out} ({res.wall_s:.1f} s)")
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


def _budget(sess, args, modes: int, out: Path | None) -> None:
    """Refuse, before anything runs, what would need more memory than --max-memory or more disk than --out has."""
    import shutil

    from uavsim.scenario.budget import check, default_limit, human

    limit = args.max_memory if args.max_memory is not None else default_limit()
    est = check(sess.scenario, sess.source, limit, modes, getattr(args, "jobs", 1), getattr(args, "batch", None),
                getattr(args, "trace", False))
    if out is None:
        return
    probe = next((p for p in [out, *out.parents] if p.exists()), None)
    if probe is not None and probe.is_dir():
        free = shutil.disk_usage(probe).free
        if est["output"] > free:
            raise ScenarioError(sess.source, "disk", f"the outputs need about {human(est['output'])}, more than the "
                                f"{human(free)} free in {out}")


def _cmd_validate(args) -> int:
    """Everything ``run`` checks before it simulates; one ``ok:`` line on success."""
    sess = open_session(args.scenario, overrides_from(args.runs, args.episodes, args.steps, args.grid, args.regions,
                                                      args.uavs, args.seed, args.mode, _sets(args.set)), args.plugins)
    _budget(sess, args, 1, None)
    s = sess.scenario
    (l1, l2), (mx, my) = s["world"]["grid"], s["world"]["regions"]
    preset = sess.registry.modes[s["mode"]]
    custom = any(name not in (None, preset[p]) for p, name in s["strategies"].items())
    extra = (f", {len(s['events'])} event{'s' * (len(s['events']) != 1)}" if s["events"] else "") + \
        (f", disaster {s['disaster']['model']}" if s["disaster"]["model"] else "")
    print(f"ok: {sess.source} (mode {s['mode']}{' with custom strategies' if custom else ''}: "
          f"{s['uav']['count']} UAVs, {l1}x{l2} grid, {mx * my} regions, "
          f"{s['episodes']} episodes x {s['steps']} steps, {s['runs']} runs{extra})")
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
    from uavsim.paper.fleetscale import format_uav_table, scaling_figure, uav_scaling

    def show(row):
        if not args.json:
            print(f"  {row['uavs']} UAVs (round {row['rounds']}): {row['wall_s']:.2f} s, peak RSS "
                  f"{row['peak_rss_mb']:.0f} MB", file=sys.stderr)

    reference = host_reference()
    rows = uav_scaling(quick=args.quick, progress=show)
    result = {"uav_scaling": rows, "host_reference_s": (reference + host_reference()) / 2}
    if args.out:
        result["figure"] = [str(Path(args.out) / f) for f in scaling_figure(rows, args.out)]
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_uav_table(rows))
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
        return _cmd_simulate(args, args.command == "compare")
    except PluginFault as exc:  # the plugin's code is wrong, not the input
        print(f"uavsim: error: {exc}", file=sys.stderr)
        return 1
    except (ScenarioError, PluginError) as exc:
        print(f"uavsim: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except StrategyError as exc:  # a plugin misbehaved mid-run: not the user's input
        print(f"uavsim: strategy error: {exc}", file=sys.stderr)
        return 1
    except (ResultError, WorkerDied) as exc:  # a fault at run time: finished runs are kept
        print(f"uavsim: error: {exc}{kept}", file=sys.stderr)
        return 1
    except OutputError as exc:  # full disk, read-only file system, permissions: the manifest stays valid
        then = "; manifest.json lists the finished runs: fix this and continue with --resume" if resumable else ""
        print(f"uavsim: error: {exc.path}: cannot write ({exc.strerror}){then}", file=sys.stderr)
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
