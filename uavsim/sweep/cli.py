"""``uavsim sweep``: its options and what the command does with them (``uavsim.cli`` dispatches here)."""

from __future__ import annotations

import sys

from uavsim.api import CMDLINE
from uavsim.scenario.options import RunOptions
from uavsim.plugin.errors import ScenarioError
from uavsim.sweep.spec import MAX_POINTS


def add_arguments(p, integer, size) -> None:
    """The options of ``uavsim sweep`` (``integer`` and ``size`` are the command line's option types)."""
    p.add_argument("sweep_file", nargs="?", metavar="SWEEP.toml",
                   help="sweep file: base scenario, [base], [axes], [[zip]], modes, runs (optional)")
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="an axis: a scenario key and its values, as TOML (repeatable: the axes form a grid)")
    p.add_argument("--scenario", help="the base scenario file (default: the sweep file's, else the embedded default)")
    p.add_argument("--modes", default=None,
                   help="comma-separated modes (default: the sweep file's, else the scenario's)")
    for opt, doc in (("--runs", "independent runs per point and mode"), ("--episodes", "episodes per run"),
                     ("--steps", "slots per episode"), ("--grid", "grid side G"), ("--regions", "number of regions M"),
                     ("--uavs", "number of UAVs N"), ("--seed", "the scenario's seed")):
        p.add_argument(opt, type=integer, help=doc)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="set a scenario key at every point (repeatable)")
    p.add_argument("-p", dest="plugins", action="append", default=[], metavar="MODULE",
                   help="import MODULE and register it as a plugin, here and on every worker (repeatable)")
    p.add_argument("--out", default="out", help="output folder (default: ./out)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler (default: $DASK_SCHEDULER_ADDRESS, else a LocalCluster)")
    add_tls_arguments(p)
    p.add_argument("--workers", type=integer, default=None,
                   help="worker processes of the LocalCluster (default: one per core)")
    p.add_argument("--batch", type=integer, default=None, help="most runs per unit of work (never changes results)")
    p.add_argument("--max-memory", type=size, default=None, metavar="SIZE",
                   help="refuse a point estimated to need more memory (default: 75%% of the machine's RAM)")
    p.add_argument("--max-points", type=integer, default=None, metavar="N",
                   help=f"refuse a sweep of more than N points (default {MAX_POINTS:,}), counted before any is built")
    p.add_argument("--plan", action="store_true",
                   help="check every point and print the plan (points, modes, units, each point's values); start no "
                        "cluster, simulate nothing, write nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted sweep into the same --out without redoing finished units")


def add_tls_arguments(p) -> None:
    """``--tls-ca-file``, ``--tls-cert``, ``--tls-key``: as ``dask scheduler`` and ``dask worker`` name them."""
    for opt, doc in (("--tls-ca-file", "the CA certificate a tls:// scheduler's certificate is checked against"),
                     ("--tls-cert", "this client's certificate for a tls:// scheduler"),
                     ("--tls-key", "this client's private key (if not in --tls-cert)")):
        p.add_argument(opt, default=None, metavar="FILE",
                       help=f"{doc} (default: Dask's configuration, distributed.comm.tls.*)")


def tls_files(args) -> tuple:
    return args.tls_ca_file, args.tls_cert, args.tls_key


def _plan_signals() -> None:
    """``--plan`` starts and writes nothing: stopped (Ctrl-C, SIGTERM), it says so, not "continue with --resume"."""
    import signal

    from uavsim.engine import interrupt

    pending = interrupt.exit_code() - 128 if interrupt.requested() else None
    interrupt.install(resumable=False)
    if pending is not None:  # a stop that came before this point is noted again, under the plan's message
        signal.raise_signal(pending)


def _print_plan(text: str) -> int:
    """Write the plan to stdout; a full disk or another write error is one line and exit 1 (a closed pipe, as
    ``| head`` closes it, is the command line's: exit 0)."""
    import os

    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        try:  # what stays in stdout's buffer must not fail again as the interpreter exits
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        print(f"uavsim: error: <stdout>: cannot write the plan ({exc.strerror or exc})", file=sys.stderr)
        return 1
    return 0


def main(args, sets: dict, modes: list[int] | None) -> int:
    from tqdm import tqdm

    from uavsim.extras import require
    from uavsim.sweep.cluster import dask_config_error

    require("uavsim sweep", config_error=dask_config_error)

    from uavsim.scenario.budget import default_limit
    from uavsim.sweep.cluster import scheduler_address
    from uavsim.sweep.runner import run_sweep
    from uavsim.sweep.spec import build

    for name in ("batch", "workers", "max_points"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ScenarioError(CMDLINE, f"--{name.replace('_', '-')}", f"must be >= 1, got {value}")
    if args.plan and args.resume:
        raise ScenarioError(CMDLINE, "--plan", "shows the whole sweep; it does not combine with --resume")
    if args.plan:
        _plan_signals()
    scheduler = scheduler_address(args.scheduler, tls_files(args))
    if scheduler and args.workers is not None:
        raise ScenarioError(CMDLINE, "--workers", "sizes the LocalCluster; with a scheduler the cluster has its own "
                            "workers")
    limit = args.max_memory if args.max_memory is not None else default_limit()
    spec = build(args.sweep_file, args.sweep, args.scenario, modes,
                 RunOptions.from_args(args, mode=None, sets=sets).overrides(), args.plugins, memory_limit=limit,
                 max_points=args.max_points if args.max_points is not None else MAX_POINTS)
    if args.plan:
        from uavsim.sweep.runner import check_out, output_names, plan_text

        check_out(args.out, output_names(spec))  # what the sweep would refuse of --out, read and not created
        return _print_plan(plan_text(spec, args.workers, args.batch, remote=scheduler is not None))
    bar = tqdm(total=None, unit="unit", disable=args.quiet or not sys.stderr.isatty(), leave=False)

    def progress(n: int, total: int) -> None:
        if bar.total != total:
            bar.total = total
            bar.refresh()
        bar.update(n)

    try:
        final = run_sweep(spec, args.out, scheduler=scheduler, workers=args.workers, batch=args.batch,
                          resume=args.resume, progress=progress)
    finally:
        bar.close()
    if not args.quiet:
        rows = sum(e["rows"] for e in final["finished"])
        print(f"wrote {final['outputs'][0]} ({rows} rows, {len(spec.points)} points x {len(final['mode_labels'])} "
              f"modes), {', '.join(final['outputs'][1:])} and manifest.json to {args.out} "
              f"({final['wall_s']:.1f} s on {final['cluster']['workers']} workers)")
    return 0
