"""The optional dependencies: what each extra of the distribution installs, and the one line that names it.

The core (``uavsim run``, ``compare``, ``validate``, ``plot`` of CSV folders, ``animate``, ``reproduce``,
the envs' own code) imports none of them. ``uavsim sweep``, ``--scheduler``, ``--format parquet``,
:func:`uavsim.load_sweep`, :func:`uavsim.run_sweep` and :meth:`uavsim.io.results.Results.to_pandas`
need the ``sweep`` extra: Dask distributed runs the units (with cryptography for the local cluster's
TLS credentials), pyarrow writes and reads Parquet, pandas is what a loaded dataset is.
"""

from __future__ import annotations

import importlib

#: The name to ``pip install`` and to ask ``importlib.metadata`` about (``uavsim`` on the public index is an
#: unrelated project). Defined here, not in :mod:`uavsim.version`: a worker's refusal of another release reads
#: that module's ``__version__`` alone, and this module must import whatever that other release's holds.
DISTRIBUTION = "uavsim-spectrum"

#: The import names each extra installs, in the order the message lists them.
EXTRAS = {"sweep": ("dask", "distributed", "pyarrow", "pandas", "cryptography")}


def install_hint(extra: str) -> str:
    """The command that installs ``extra``, quoted for every shell (double quotes: POSIX shells, cmd and
    PowerShell alike keep the brackets)."""
    return f'pip install "{DISTRIBUTION}[{extra}]"'


class MissingExtra(ImportError):
    """A feature needs optional dependencies that are not installed; the message says which extra installs them.

    The command line prints it as one ``uavsim: error:`` line and exits 2.
    """


def missing_modules(modules, config_error=None) -> list[str]:
    """Import each of ``modules``; the names that are not installed, in order (see :func:`require` for
    ``config_error``)."""
    missing = []
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
        except ValueError as exc:
            bad = config_error(exc) if config_error is not None else None
            if bad is None:
                raise
            raise bad from None
    return missing


def require(feature: str, modules: tuple[str, ...] | None = None, extra: str = "sweep", config_error=None) -> None:
    """Raise :class:`MissingExtra` naming ``feature`` unless every module of ``modules`` (default: all of
    ``extra``'s) imports. The modules are imported: the feature is about to use them.

    ``config_error(exc)``, if given, is the one-line error for a ``ValueError`` a module raised as it was
    imported (dask reads its YAML configuration then: :func:`uavsim.sweep.cluster.dask_config_error`), or
    None to let ``exc`` through.
    """
    missing = missing_modules(modules or EXTRAS[extra], config_error)
    if missing:
        raise MissingExtra(f"{feature} needs the optional dependencies of the {extra} extra ({', '.join(missing)} "
                           f"not installed): {install_hint(extra)}")
