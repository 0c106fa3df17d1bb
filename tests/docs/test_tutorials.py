"""The tutorials (docs/tutorials/*.ipynb) are stored with the outputs a fresh run of them gives.

The site shows the stored outputs (executing the notebooks at every build would take longer than the
whole build may), so the slow test runs each notebook again, in a temporary checkout layout, and
compares what every cell printed and showed. After changing a notebook or what it shows, store the
new outputs with ``python tests/docs/test_tutorials.py`` (all) or ``python tests/docs/test_tutorials.py NAME.ipynb``.
"""

from __future__ import annotations

import io
import shutil
import sys
import tempfile
from base64 import b64decode
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[2]
TUTORIALS = ROOT / "docs" / "tutorials"
NAMES = ["01-compare-the-modes.ipynb", "02-your-own-strategy-plugin.ipynb", "03-wildfire-animated.ipynb"]
#: What a cell may take at most: the tutorials run in seconds; this only stops a hung kernel.
CELL_TIMEOUT_S = 900


def execute(path: Path, workdir: Path) -> nbformat.NotebookNode:
    """``path`` run top to bottom in ``workdir``/docs/tutorials, beside a copy of the checkout's scenarios/.

    The notebook reads ``../../scenarios/`` as it does in the checkout, and writes its ``out/`` into
    the temporary folder, never into ``docs/``.
    """
    from nbclient import NotebookClient

    shutil.copytree(ROOT / "scenarios", workdir / "scenarios")
    here = workdir / "docs" / "tutorials"
    here.mkdir(parents=True)
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3", record_timing=False,
                            resources={"metadata": {"path": str(here)}})
    client.execute()
    return nb


def _image(mime: str, data: str) -> tuple:
    """An image as its kind, size and frame count: its bytes follow the installed Pillow and matplotlib."""
    from PIL import Image

    with Image.open(io.BytesIO(b64decode(data))) as im:
        return mime, im.size, getattr(im, "n_frames", 1)


def shown(nb: nbformat.NotebookNode) -> list[list]:
    """What every code cell printed and showed, in a form two runs can be compared by."""
    cells = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        outputs = []
        for out in cell.outputs:
            if out.output_type == "stream":
                outputs.append(("stream", out.name, out.text))
            elif out.output_type in ("execute_result", "display_data"):
                outputs.append((out.output_type, {mime: _image(mime, value) if mime.startswith("image/") and
                                                  mime != "image/svg+xml" else value
                                                  for mime, value in sorted(out.data.items())}))
            else:
                outputs.append((out.output_type, out.get("ename"), out.get("evalue")))
        cells.append(outputs)
    return cells


def store(name: str) -> None:
    """Run tutorial ``name`` and store it with its outputs."""
    path = TUTORIALS / name
    with tempfile.TemporaryDirectory() as tmp:
        nb = execute(path, Path(tmp))
    nbformat.validate(nb)
    nbformat.write(nb, path)


def test_tutorials_are_stored_with_their_outputs():
    """Three tutorials, valid notebooks, every code cell run in order with outputs and no error."""
    assert sorted(p.name for p in TUTORIALS.glob("*.ipynb")) == NAMES
    for name in NAMES:
        nb = nbformat.read(TUTORIALS / name, as_version=4)
        nbformat.validate(nb)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), name
        assert any(c.outputs for c in code), name
        for c in code:
            assert all(o.output_type != "error" for o in c.outputs), (name, c.source[:60])
            text = "".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", "")) for o in c.outputs)
            assert tempfile.gettempdir() not in text, (name, "an output names a temporary folder")


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_stored_outputs_are_those_of_a_fresh_run(name, tmp_path):
    """Every cell prints and shows now what the stored notebook shows (images: kind, size and frames)."""
    stored = nbformat.read(TUTORIALS / name, as_version=4)
    fresh = execute(TUTORIALS / name, tmp_path)
    sources = [c.source for c in stored.cells if c.cell_type == "code"]
    for k, (old, new) in enumerate(zip(shown(stored), shown(fresh))):
        assert old == new, (f"{name}: code cell {k + 1} ({sources[k][:60]!r}) shows something else now; "
                            f"store the new outputs with `python tests/docs/test_tutorials.py {name}`")


if __name__ == "__main__":
    for arg in sys.argv[1:] or NAMES:
        store(Path(arg).name)
        print(f"stored {TUTORIALS / Path(arg).name}")
