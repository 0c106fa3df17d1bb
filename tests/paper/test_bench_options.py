"""``uavsim bench`` times one thing at a time: ``--uavs``, ``--env`` and ``--sweep`` together are refused in one line."""

from __future__ import annotations

import itertools

import pytest

from conftest import run_main

WHAT = ("--uavs", "--env", "--sweep")


@pytest.mark.parametrize("first, second", list(itertools.permutations(WHAT, 2)))
def test_two_benches_at_once_are_refused_before_either_runs(first, second):
    r = run_main("bench", "--quick", first, second)
    assert (r.returncode, r.stdout, r.stderr) == (
        2, "", f"uavsim: error: <command line>: argument {second}: not allowed with argument {first}\n")


def test_all_three_are_refused_too():
    r = run_main("bench", *WHAT)
    assert (r.returncode, r.stdout, r.stderr) == (
        2, "", "uavsim: error: <command line>: argument --env: not allowed with argument --uavs\n")
