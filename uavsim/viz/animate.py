"""``uavsim animate``: one run of an output folder as a GIF or MP4, from its ``positions.npz``.

Each frame shows the grid with the regions shaded by priority and the hazard
on top (a wildfire's burning and burnt-out cells), PT, PR and the EC, every
UAV at its cell with its role (the relay linked to PT and PR), re-allocation
flights as they happen, a clock in slots and episodes, and the sum throughput
so far in a small inset.

Legibility: a hazard cell is drawn as a tile smaller than its cell, so that a
grout of the region's priority shade stays visible around it, and every
region's label gives its priority; the EC is a purple diamond, never a square
of the fire's colours; a flight is drawn only for a live UAV, from where it
took off to where the UAV is drawn now.

Speed: the static parts (axes, ticks, borders, legend, colour bar) are drawn
once; each frame restores that background and draws only the artists that
change (blitting on the Agg canvas). The writers take the canvas as it is
instead of redrawing the whole figure, which is what made frames slow.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from uavsim.engine import interrupt

from uavsim.viz import style
from uavsim.io import safepath
from uavsim.io.outfolder import CMDLINE, check_out_file, episode_range, read_manifest
from uavsim.io.atomic import OutputError, file_mode, replacing
from uavsim.io.positions_file import ROLES, Record
from uavsim.plugin.errors import ScenarioError

SIZE, DPI, FPS = (5.6, 4.4), 100, 10  # 560 x 440 pixels: even sides, as H.264 wants
#: The most frames one animation draws unless --max-frames says otherwise (about 2 minutes of drawing here).
MAX_FRAMES = 2000
#: The image draws a cell as SUB x SUB pixels; a hazard tile leaves its first row and column (a fifth of the
#: cell, on two sides) to the region's priority shade.
SUB = 5
EC_MARKER = "D"


def add_arguments(p) -> None:
    p.add_argument("folder", metavar="OUT", help="output folder of `uavsim run --positions`")
    p.add_argument("--run", type=int, default=0, help="the run to show (default 0)")
    p.add_argument("--episodes", metavar="A:B", help="episodes A to B-1, counted from 0 (default: all)")
    p.add_argument("--every", type=int, default=1, metavar="K", help="show every K-th recorded frame (default 1)")
    p.add_argument("--out", metavar="FILE", help="FILE.gif, FILE.mp4 (needs ffmpeg) or FILE.png (the last frame "
                   "as a still; default: OUT/animation-run-R.gif)")
    p.add_argument("--fps", type=int, default=FPS, help=f"frames per second (default {FPS})")
    p.add_argument("--max-frames", type=int, default=MAX_FRAMES, metavar="N",
                   help=f"refuse to draw more than N frames (default {MAX_FRAMES}; memory stays flat whatever N)")
    p.add_argument("--max-memory", type=_size, default=None, metavar="SIZE",
                   help="refuse, before drawing, an animation estimated to need more memory (4G, 512M or bytes; "
                   "default: 75%% of the machine's RAM)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _size(text: str) -> int:
    import argparse

    from uavsim.scenario.budget import parse_size

    try:
        return parse_size(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a size such as 4G, 512M or bytes, got {text!r}") from None


def canvas_image(fig):
    """What the canvas holds now, as a Pillow image."""
    from PIL import Image

    return Image.frombuffer("RGBA", fig.canvas.get_width_height(), bytes(fig.canvas.buffer_rgba()), "raw", "RGBA",
                            0, 1)


def streaming_gif(fps: int):
    """A matplotlib movie writer that writes each GIF frame to the file as it is grabbed.

    matplotlib's PillowWriter (and Pillow's own ``save_all``) keep every frame until the end, so memory grew
    with the animation's length; here each frame (the canvas as drawn, quantized to its own 256 colours) is
    encoded by Pillow's GIF encoder and written at once, and memory stays flat however many frames there are.
    """
    from matplotlib.animation import AbstractMovieWriter
    from PIL import GifImagePlugin, Image

    class StreamingGIF(AbstractMovieWriter):
        def setup(self, fig, outfile, dpi=None):
            super().setup(fig, outfile, dpi)
            self.frames = 0
            self.file = open(outfile, "wb")

        def grab_frame(self, **savefig_kwargs):
            frame = canvas_image(self.fig).convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT,
                                                                   dither=Image.Dither.NONE)
            duration = int(1000 / self.fps)
            if self.frames == 0:  # the file's header: the first frame's palette, loop for ever
                header, _ = GifImagePlugin.getheader(frame, info={"loop": 0, "duration": duration})
                self.file.write(b"".join(header))
            self.file.write(b"".join(GifImagePlugin.getdata(frame, duration=duration, include_color_table=True)))
            self.frames += 1

        def finish(self):
            self.file.write(b";")  # the GIF trailer
            self.file.flush()
            os.fsync(self.file.fileno())
            self.file.close()

    return StreamingGIF(fps=fps)


def _writer(path: Path, fps: int):
    """A writer that takes the frame already drawn on the canvas and streams it: GIF, or FFMpegWriter for MP4."""
    from matplotlib.animation import FFMpegWriter

    class CanvasMP4(FFMpegWriter):
        def grab_frame(self, **savefig_kwargs):
            self._proc.stdin.write(bytes(self.fig.canvas.buffer_rgba()))

    if path.suffix.lower() == ".gif":
        return streaming_gif(fps)
    writer = CanvasMP4(fps=fps, codec="h264")
    writer.frame_format = "rgba"
    return writer


def check_out(path: Path) -> None:
    from matplotlib.animation import FFMpegWriter

    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4", ".png"):
        raise ScenarioError(CMDLINE, "--out", f"unknown format {path.suffix or '(none)'!r}: give FILE.gif, "
                            "FILE.mp4 or FILE.png (one still)")
    if suffix == ".mp4" and not FFMpegWriter.isAvailable():
        raise ScenarioError(CMDLINE, "--out", "MP4 needs ffmpeg, which is not installed here: install it, "
                            "or write FILE.gif")
    check_out_file(path)
    safepath.no_link(path, "writes an output")  # as every atomic write (the GIF's writer needs a path of its own)


def legend_handles(hazard: bool, fire, burnt) -> list:
    """What the markers and colours of a frame mean."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], marker="o", color=style.UAV_COLOUR, markeredgecolor="k", linestyle="none", label="sensing UAV"),
        Line2D([], [], marker="*", color=style.YELLOW, markeredgecolor="k", markersize=10, linestyle="none",
               label="relay UAV"),
        Line2D([], [], marker="o", markerfacecolor="white", markeredgecolor="k", linestyle="none",
               label="idle UAV"),
        Line2D([], [], marker="X", color="0.55", markeredgecolor="k", linestyle="none", label="failed / dead"),
        Line2D([], [], color="k", linestyle="--", linewidth=0.9, label="re-allocation flight"),
        Line2D([], [], marker="^", color=style.PRIMARY_COLOUR, linestyle="none", label="PT"),
        Line2D([], [], marker="v", color=style.PRIMARY_COLOUR, linestyle="none", label="PR"),
        Line2D([], [], marker=EC_MARKER, color=style.EC_COLOUR, markeredgecolor="k", linestyle="none", label="EC"),
    ]
    if hazard:
        handles += [Line2D([], [], marker="s", color=fire, markeredgecolor="none", linestyle="none", label="burning"),
                    Line2D([], [], marker="s", color=burnt, markeredgecolor="none", linestyle="none",
                           label="burnt out")]
    return handles


class Scene:
    """The figure of a run: static background once, then the artists that change, frame by frame."""

    def __init__(self, rec: Record, frames: np.ndarray) -> None:
        from matplotlib.collections import LineCollection
        from matplotlib.colors import Normalize, to_rgba

        pyplot = style.plt()
        self.rec, self.frames = rec, frames
        m = rec.meta
        (l1, l2), (mx, my) = m["grid"], m["regions"]
        r1, r2 = l1 // mx, l2 // my
        self.steps, self.episodes = m["steps"], m["episodes"]
        with pyplot.rc_context(style.rc()):
            fig = self.fig = pyplot.figure(figsize=SIZE, dpi=DPI)
            ax = self.ax = fig.add_axes([0.07, 0.09, 0.60, 0.78])
            ins = self.ins = fig.add_axes([0.74, 0.12, 0.23, 0.24])
            cax = fig.add_axes([0.74, 0.47, 0.23, 0.025])
        # Regions and cells: the UAV at cell (x, y) stands at the point (x, y), as in the channel model.
        cell_region = (np.arange(l1)[:, None] // r1) * my + np.arange(l2)[None, :] // r2
        self.cell_region = cell_region.T  # rows are y for imshow
        self.hazard = None if rec.hazard is None else rec.hazard[:, :, :].transpose(0, 2, 1)
        # The image at SUB pixels per cell: which cell each pixel is, and which pixels are a hazard tile.
        self.up_y, self.up_x = np.arange(l2 * SUB) // SUB, np.arange(l1 * SUB) // SUB
        self.tile = ((np.arange(l2 * SUB) % SUB)[:, None] > 0) & ((np.arange(l1 * SUB) % SUB)[None, :] > 0)
        self.cmap = pyplot.get_cmap("Blues")
        top = float(rec.priority[frames].max()) or 1.0
        self.norm = Normalize(0.0, top)
        fire, burnt = (np.array(to_rgba(c)) for c in (style.FIRE_COLOUR, style.BURNT_COLOUR))
        self.fire, self.burnt = fire, burnt
        anim = dict(animated=True)
        self.image = ax.imshow(np.zeros((l2 * SUB, l1 * SUB, 4)), origin="lower",
                               extent=(-0.5, l1 - 0.5, -0.5, l2 - 0.5),
                               interpolation="nearest", zorder=0, **anim)
        # Borders and region names go over the image, so they are redrawn with it.
        grid_lines = [ax.axvline(i * r1 - 0.5, color="0.35", linewidth=0.6, linestyle="--", **anim)
                      for i in range(mx + 1)]
        grid_lines += [ax.axhline(j * r2 - 0.5, color="0.35", linewidth=0.6, linestyle="--", **anim)
                       for j in range(my + 1)]
        # Each region's name and priority, on a light box that stays legible over the fire.
        self.region_labels = [ax.text(k // my * r1 + 0.1, (k % my + 1) * r2 - 1.4, f"R{k}", fontsize=5.5,
                                      color="0.15", style="italic", zorder=1,
                                      bbox=dict(boxstyle="square,pad=0.12", facecolor="white", edgecolor="none",
                                                alpha=0.75), **anim) for k in range(mx * my)]
        grid_lines += self.region_labels
        nodes = rec.nodes[frames]
        xs = np.concatenate([[-0.5, l1 - 0.5], nodes[:, :, 0].ravel()])
        ys = np.concatenate([[-0.5, l2 - 0.5], nodes[:, :, 1].ravel()])
        ax.set_xlim(xs.min() - 1.0, xs.max() + 1.0)
        ax.set_ylim(ys.min() - 1.0, ys.max() + 1.0)
        ax.set_aspect("equal")
        ax.set_xlabel("x (cells)")
        ax.set_ylabel("y (cells)")
        label = f"mode {m['mode']}"
        fig.text(0.07, 0.955, f"{style.drawn_text(m['name'])}: {label}, run {rec.run}", fontsize=8, fontweight="bold")
        self.clock = fig.text(0.07, 0.905, "", fontsize=8, **anim)
        # Nodes, the relay link, flights, UAVs: one artist per kind, data set per frame.
        self.link, = ax.plot([], [], color=style.PRIMARY_COLOUR, linewidth=0.8, linestyle=":", zorder=2, **anim)
        self.paths = LineCollection([], colors="k", linewidths=0.9, linestyles="--", zorder=3, **anim)
        ax.add_collection(self.paths)
        node = dict(markersize=8, markeredgecolor="white", markeredgewidth=0.8, linestyle="none", zorder=5, **anim)
        self.pt, = ax.plot([], [], marker="^", color=style.PRIMARY_COLOUR, **node)
        self.pr, = ax.plot([], [], marker="v", color=style.PRIMARY_COLOUR, **node)
        self.ec, = ax.plot([], [], marker=EC_MARKER, color=style.EC_COLOUR, clip_on=False,
                           **{**node, "markeredgecolor": "k"})
        uav = dict(linestyle="none", zorder=6, markeredgecolor="k", markeredgewidth=0.7, **anim)
        self.marks = {
            "sensing": ax.plot([], [], marker="o", markersize=7, color=style.UAV_COLOUR, **uav)[0],
            "relay": ax.plot([], [], marker="*", markersize=12, color=style.YELLOW, **uav)[0],
            "idle": ax.plot([], [], marker="o", markersize=7, markerfacecolor="white", **uav)[0],
            "down": ax.plot([], [], marker="X", markersize=7, color="0.55", **uav)[0],
        }
        self.labels = [ax.text(0, 0, str(u), fontsize=6, fontweight="bold", zorder=7, **anim)
                       for u in range(rec.cells.shape[1])]
        # The inset: sum throughput per slot (mean over the recording window) so far.
        t = rec.time[frames]
        ins.set_xlim(t[0] - 1, t[-1] + 1)
        hi = float(rec.sum_rate[frames].max())
        ins.set_ylim(0, hi * 1.08 if hi > 0 else 1.0)
        ins.set_title("sum throughput per slot", fontsize=6, pad=2)
        ins.set_xlabel("mission slot", fontsize=6, labelpad=1)
        ins.tick_params(labelsize=5.5, pad=1)
        ins.grid(True, alpha=0.3)
        self.curve, = ins.plot([], [], color=style.mode_colour(m["mode"]), linewidth=1.0, **anim)
        sm = pyplot.cm.ScalarMappable(norm=self.norm, cmap=self.cmap)
        bar = fig.colorbar(sm, cax=cax, orientation="horizontal")
        bar.set_label("region priority" + (f" (from the {m['disaster']})" if m["disaster"] else ""),
                      fontsize=6)
        bar.ax.tick_params(labelsize=5.5)
        proxies = legend_handles(self.hazard is not None, fire, burnt)
        fig.legend(handles=proxies, loc="upper left", bbox_to_anchor=(0.73, 0.90), fontsize=6, frameon=False,
                   ncol=1, handletextpad=0.3, borderaxespad=0.0, labelspacing=0.35)
        self.dynamic = [self.image, *grid_lines, self.link, self.paths, self.pt, self.pr, self.ec, *self.marks.values(),
                        *self.labels, self.clock, self.curve]
        fig.canvas.draw()
        self.background = fig.canvas.copy_from_bbox(fig.bbox)
        self.stride = int(np.median(np.diff(rec.time[frames]))) if len(frames) > 1 else m["every"]

    def live(self, i: int) -> np.ndarray:
        """Which UAVs are drawn alive in frame ``i`` (not absent, failed or dead)."""
        names = np.array(ROLES)[self.rec.role[i]]
        return (names != "absent") & (names != "failed") & ((names == "idle") | self.rec.alive[i])

    def positions(self, i: int) -> tuple[np.ndarray, list]:
        """Where each UAV is drawn in frame ``i``, and the flight paths shown.

        A flight is shown for a live UAV while it flies and for two frames after (a flight of a few slots falls
        between frames): from its take-off cell to where the UAV is drawn, through its landing cell once it has
        landed, so that the line always ends at the UAV."""
        rec, t = self.rec, int(self.rec.time[i])
        pos = rec.cells[i].astype(float)
        live = self.live(i)
        shown = []
        for time, u, fx, fy, tx, ty, slots in rec.flights:
            if not time < t <= time + max(slots, 2 * self.stride) or not live[u]:
                continue
            left = int(rec.flight[i, u])
            if slots and left:  # still on its way: part of the flight done
                done = (slots - left) / slots
                pos[u] = (fx + (tx - fx) * done, fy + (ty - fy) * done)
                shown.append((u, [(fx, fy)]))
            else:
                shown.append((u, [(fx, fy), (tx, ty)]))
        segments = [[*path, tuple(pos[u])] for u, path in shown]
        return pos, segments

    def clock_text(self, t: int) -> str:
        """The clock of a frame after ``t`` mission slots (at 0: the first episode's start)."""
        e = max(t - 1, 0) // self.steps
        return f"episode {e + 1}/{self.episodes}   slot {t - e * self.steps}/{self.steps}   (mission slot {t})"

    def draw(self, k: int) -> None:
        """Frame ``k`` of the selection onto the canvas."""
        rec, i = self.rec, int(self.frames[k])
        fig = self.fig
        fig.canvas.restore_region(self.background)
        rgba = self.cmap(0.05 + 0.6 * self.norm(rec.priority[i]))[self.cell_region][self.up_y][:, self.up_x]
        if self.hazard is not None:
            h = self.hazard[i][self.up_y][:, self.up_x]
            rgba[(h > 0) & self.tile] = self.fire
            rgba[(h < 0) & self.tile] = self.burnt
        self.image.set_data(rgba)
        for region, text in enumerate(self.region_labels):
            text.set_text(f"R{region} {rec.priority[i][region]:.2f}")
        pos, segments = self.positions(i)
        role, alive = rec.role[i], rec.alive[i]
        names = np.array(ROLES)[role]
        down = (names == "failed") | ((names != "absent") & (names != "idle") & ~alive)
        kinds = {"sensing": (names == "sensing") & ~down, "relay": (names == "relay") & ~down,
                 "idle": (names == "idle") & ~down, "down": down}
        for kind, mask in kinds.items():
            self.marks[kind].set_data(pos[mask, 0], pos[mask, 1])
        for u, text in enumerate(self.labels):
            text.set_visible(names[u] != "absent")
            text.set_position((pos[u, 0] + 0.6, pos[u, 1] + 0.6))
        pt, pr, ec = rec.nodes[i]
        self.pt.set_data([pt[0]], [pt[1]])
        self.pr.set_data([pr[0]], [pr[1]])
        self.ec.set_data([ec[0]], [ec[1]])
        relay = np.flatnonzero(kinds["relay"])
        if len(relay):
            r = pos[relay[0]]
            self.link.set_data([pt[0], r[0], pr[0]], [pt[1], r[1], pr[1]])
        else:
            self.link.set_data([], [])
        self.paths.set_segments(segments)
        self.clock.set_text(self.clock_text(int(rec.time[i])))
        upto = self.frames[:k + 1]
        self.curve.set_data(rec.time[upto], rec.sum_rate[upto])
        for artist in self.dynamic:
            fig.draw_artist(artist)


def animate(folder, run: int = 0, episodes: str | None = None, every: int = 1, out=None, fps: int = FPS,
            progress: bool = False, max_frames: int = MAX_FRAMES, max_memory: int | None = None) -> Path:
    """Write the animation of ``run`` of ``folder``; return its path.

    At most ``max_frames`` frames are drawn (:data:`MAX_FRAMES` by default): more is refused before drawing.
    The run's record and the figure are estimated first (:func:`uavsim.scenario.budget.check_animate`): more
    than ``max_memory`` bytes (default: 75% of the RAM) is refused before the record is read.
    """
    from tqdm import tqdm

    folder = Path(folder)
    manifest = read_manifest(folder)  # a finished run's folder, checked
    for key, value in (("--every", every), ("--fps", fps), ("--max-frames", max_frames)):
        if value < 1:
            raise ScenarioError(CMDLINE, key, f"must be >= 1, got {value}")
    if fps > 1000:
        raise ScenarioError(CMDLINE, "--fps", f"must be <= 1000, got {fps}")
    path = Path(out) if out is not None else folder / f"animation-run-{run}.gif"
    check_out(path)
    from uavsim.scenario.budget import check_animate

    every_slots = manifest.get("identity", {}).get("positions", 1)  # as run --positions recorded it
    check_animate(manifest["scenario"], str(folder / "positions.npz"), every_slots if isinstance(every_slots, int)
                  and every_slots >= 1 else 1, max_memory)
    rec = Record(folder, run, manifest)
    lo, hi = episode_range(episodes, rec.meta["episodes"])
    steps = rec.meta["steps"]
    frames = np.flatnonzero((rec.time > lo * steps) & (rec.time <= hi * steps))[::every]
    if len(frames) == 0:
        raise ScenarioError(CMDLINE, "--episodes", f"no recorded frame in episodes {lo}:{hi} (recorded every "
                            f"{rec.meta['every']} slots)")
    if path.suffix.lower() != ".png" and len(frames) > max_frames:
        raise ScenarioError(CMDLINE, "--max-frames", f"{len(frames)} frames chosen, more than {max_frames}: choose "
                            "fewer with --episodes A:B or --every K, or raise --max-frames")
    scene = Scene(rec, frames)
    if path.suffix.lower() == ".png":  # a still: the selection's last frame
        try:
            scene.draw(len(frames) - 1)
            with replacing(path, ".png") as tmp:
                canvas_image(scene.fig).save(tmp, format="PNG", optimize=True)
        finally:
            style.plt().close(scene.fig)
        return path
    writer = _writer(path, fps)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        style.plt().close(scene.fig)
        raise OutputError(path, exc) from None
    try:
        os.fchmod(fd, file_mode())  # as every other output: the umask's mode, not mkstemp's 0600
    finally:
        os.close(fd)
    try:
        writer.setup(scene.fig, tmp, dpi=DPI)
        for k in tqdm(range(len(frames)), unit="frame", leave=False, disable=not progress):
            scene.draw(k)
            writer.grab_frame()
            interrupt.check()
        writer.finish()
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        style.plt().close(scene.fig)
    return path


def main(args) -> int:
    path = animate(args.folder, args.run, args.episodes, args.every, args.out, args.fps,
                   progress=not args.quiet and sys.stderr.isatty(), max_frames=args.max_frames,
                   max_memory=getattr(args, "max_memory", None))
    if not args.quiet:
        print(f"wrote {path}")
    return 0
