"""The tests mirror the packages: each test file sits in the folder of the package it tests, or of its suite.

A contributor who changes ``uavsim/io/checkpoint.py`` finds its tests in ``tests/io/``; the suites that
cut across packages (goldens, the validation corpus, faults through the CLI, the docs, ...) have folders
of their own, listed here with what they hold.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "tests"

#: Folders that test no single package, and what each holds.
SUITES = {
    "cli": "the real command line end to end (uavsim/cli.py, uavsim/api.py)",
    "golden": "whole runs against stored digests, with the digest files",
    "corpus": "the validation corpus (invalid/) and fuzzing of the contract",
    "faults": "faults and hostile files through the command line",
    "docs": "every code block of the site and the stored tutorials",
    "structure": "the tree itself: layers, argument lists, one declaration, install, distribution, this layout",
    "training": "the training recipes and scripts of examples/",
    "reproducibility": "the same bytes on every kind of CPU",
}
#: Folders of test support that hold no tests.
SUPPORT = {"example_plugins"}


def _packages() -> set[str]:
    """The package folders the tests may mirror: uavsim's subpackages and the built-in plugins' folder."""
    names = {p.parent.name for p in (ROOT / "uavsim").glob("*/__init__.py")}
    return names | {"plugins"}


def test_no_test_file_sits_at_the_top_of_tests():
    assert sorted(p.name for p in TESTS.glob("test_*.py")) == []


def test_every_test_folder_is_a_package_or_a_named_suite():
    folders = {d.name for d in TESTS.iterdir() if d.is_dir() and not d.name.startswith((".", "_"))}
    unknown = folders - _packages() - set(SUITES) - SUPPORT
    assert unknown == set(), f"test folders that mirror no package and are no listed suite: {sorted(unknown)}"


def test_a_suite_is_not_named_like_a_package():
    assert set(SUITES) & _packages() == set()


def test_test_file_names_are_unique_across_folders():
    # Test modules are imported by their file name (tests/conftest.py puts every folder on sys.path).
    names = [p.name for p in TESTS.glob("*/test_*.py")]
    assert sorted(n for n in set(names) if names.count(n) > 1) == []
