"""Sweeps: many scenario points x modes x runs on Dask distributed, results as one Parquet dataset.

:mod:`uavsim.sweep.spec` reads the axes (a sweep file, ``--sweep``) and checks
every point before anything runs; :mod:`uavsim.sweep.cluster` connects to a
Dask cluster (a ``LocalCluster`` or a scheduler's address) and runs units of
work on it; :mod:`uavsim.sweep.work` is what a worker executes;
:mod:`uavsim.sweep.runner` ties them together and writes the outputs;
:mod:`uavsim.sweep.summary` computes ``summary.csv`` and the figures.
"""
