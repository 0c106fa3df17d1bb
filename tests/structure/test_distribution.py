"""The distribution is ``uavsim-spectrum``: ``uavsim`` on the public index is another project.
The import package, the command and the plugins' entry-point group stay ``uavsim``."""

import importlib.metadata as metadata
import re
import tomllib
from pathlib import Path

import pytest

import uavsim
from conftest import run_cli
from uavsim.version import DISTRIBUTION, __version__

ROOT = Path(__file__).resolve().parents[2]


def test_pyproject_names_the_distribution_and_reads_the_version_from_the_package():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["name"] == DISTRIBUTION == "uavsim-spectrum"
    assert "version" not in project and project["dynamic"] == ["version"]
    assert project["scripts"] == {"uavsim": "uavsim.cli:main"}
    assert all(not r.startswith("uavsim[") for extra in project["optional-dependencies"].values() for r in extra)


def test_the_installed_metadata_is_the_new_name_with_the_package_version():
    dist = metadata.distribution(DISTRIBUTION)
    assert dist.version == metadata.version(DISTRIBUTION) == __version__ == uavsim.__version__
    scripts = [ep for ep in dist.entry_points if ep.group == "console_scripts"]
    assert [(ep.name, ep.value) for ep in scripts] == [("uavsim", "uavsim.cli:main")]
    # The built-in strategies register through the group `uavsim`, from this distribution.
    ours = [ep for ep in metadata.entry_points(group="uavsim") if ep.value.startswith("uavsim_plugins.")]
    assert ours and {ep.dist.name for ep in ours} == {DISTRIBUTION}
    assert {ep.name for ep in ours} >= {"uavsim_plugins.modes", "uavsim_plugins.wildfire"}


@pytest.mark.slow
def test_the_command_still_answers_as_uavsim():
    r = run_cli("--version")
    # "uavsim 0.1.0", with "(git COMMIT[, with uncommitted changes])" when run from a checkout; then the provenance
    assert r.returncode == 0
    assert re.fullmatch(rf"uavsim {re.escape(__version__)}( \(git [0-9a-f]{{40}}(, with uncommitted changes)?\))?",
                        r.stdout.splitlines()[0])
