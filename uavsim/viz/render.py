"""``render()`` of :mod:`uavsim.env`: the run drawn as ``uavsim animate`` draws it, live.

One drawing code: the frame is :class:`uavsim.viz.animate.Scene`'s, from a record
kept by :class:`uavsim.record.positions.PositionRecord`, the observer of ``run
--positions``, registered on the env's session with a frame every slot. So
``render()`` shows what ``uavsim animate`` would show of the same slot: regions
shaded by priority, the hazard, PT, PR, the EC, every UAV with its role, the
re-allocation flights, the clock and the sum throughput so far. Nothing is
written to disk.

``render_mode="rgb_array"`` returns the frame, uint8 ``(440, 560, 3)``;
``"human"`` shows it in a Tk window (it needs a display).
"""

from __future__ import annotations

import numpy as np

from uavsim.viz import style
from uavsim.viz.animate import Scene
from uavsim.record.positions import PositionRecord


class LiveRecord(PositionRecord):
    """The positions record of the env's runs, in memory, one frame per slot; never written."""

    def __init__(self) -> None:
        super().__init__(out=".", every=1)
        self.batch = None

    def _begin(self, batch) -> None:
        super()._begin(batch)
        # Frame k is recorded after mission slot k + 1: the clock of the frames not drawn yet is known.
        self.frames["time"][:] = np.arange(1, len(self.frames["time"]) + 1)

    # Not the file-writing hooks of run --positions: overridden without the hook marker.
    def uavsim_episode_end(self, batch, episode, record):
        pass

    def uavsim_write_outputs(self, out, results, scenario):
        return []


class Frames:
    """Lane ``lane`` of a :class:`LiveRecord`, with the attributes of :class:`uavsim.viz.animate.Record` (views)."""

    def __init__(self, live: LiveRecord, lane: int, meta: dict) -> None:
        self.meta, self.run = meta, live.batch.runs[lane]
        f = live.frames
        self.time = f["time"]
        for key in ("cells", "role", "alive", "flight", "priority", "nodes", "sum_rate"):
            setattr(self, key, f[key][lane])
        self.hazard = f["hazard"][lane] if "hazard" in f else None
        self.live, self.lane = live, lane

    @property
    def flights(self) -> np.ndarray:
        return np.asarray(self.live.flights[self.lane], dtype=np.int64).reshape(-1, 7)


class LiveScene(Scene):
    """The animation's scene whose clock is the env's: at an episode's start it says so."""

    def __init__(self, rec, frames, episode) -> None:
        self.episode = episode  # () -> the current episode, counted from 0
        super().__init__(rec, frames)

    def clock_text(self, t: int) -> str:
        e = self.episode()
        return (f"episode {e + 1}/{self.episodes}   slot {t - e * self.steps}/{self.steps}   "
                f"(mission slot {t})")


def episode_of(batch) -> int:
    """The episode (from 0) a stepped batch is in: waiting for its first slot, in it, or at its end."""
    now, steps, t = int(batch.env.now), batch.steps, batch.driver.t
    if t is None:  # at an episode's end, after its record
        return max(now - 1, 0) // steps
    return now // steps if t == 0 else (now - t) // steps


class Renderer:
    """Frames of the env's current run (see the module doc)."""

    def __init__(self, session, mode: str) -> None:
        from uavsim.scenario.budget import check_render

        # The record of a frame every slot and the figure: refused (ScenarioError) before any is allocated.
        check_render(session.scenario, session.source)
        self.session, self.mode = session, mode
        self.live = LiveRecord()
        session.pm.register(self.live, name=f"uavsim.render-{id(self)}")
        self.scene = None
        self.window = None

    def close(self) -> None:
        if self.scene is not None:
            style.plt().close(self.scene.fig)
            self.scene = None
        if self.window is not None:
            self.window.close()
            self.window = None
        if self.session.pm.is_registered(self.live):
            self.session.pm.unregister(self.live)

    def render(self, batch, lane: int = 0):
        live = self.live
        if live.batch is not batch.view:
            raise RuntimeError("render(): this run was not recorded from its start")
        k, done = live.frame, int(batch.env.now)
        if k < len(live.frames["time"]) and (k == 0 or live.frames["time"][k - 1] != done):
            # Between slots (an episode's start): the state as it is now, in the next frame (overwritten later).
            view = batch.view
            live.capture(view, k, done, live._cells(view), live.frames["sum_rate"][:, k - 1] if k else 0.0)
            k += 1
        if self.scene is None or self.scene.rec.live.batch is not batch.view:
            self._new_scene(batch, lane)
        self._limits(k - 1)
        self.scene.draw(k - 1)
        rgb = np.asarray(self.scene.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.mode == "human":
            if self.window is None:
                self.window = Window(batch.scenario.name)
            self.window.show(rgb)
            return None
        return rgb

    def _new_scene(self, batch, lane: int) -> None:
        if self.scene is not None:
            style.plt().close(self.scene.fig)
        s, w = batch.scenario, batch.scenario.world
        meta = {"mode": batch.label, "every": 1, "grid": list(w.grid), "regions": list(w.regions),
                "steps": s.steps, "episodes": s.episodes, "disaster": s.disaster.model, "name": s.name}
        rec = Frames(self.live, lane, meta)
        self.scene = LiveScene(rec, np.arange(len(rec.time)), lambda: episode_of(batch))
        self.top = self.scene.norm.vmax
        self.ceiling = self.scene.ins.get_ylim()[1]

    def _limits(self, i: int) -> None:
        """Grow the colour scale and the inset's height when the run goes beyond them (the background redrawn)."""
        sc = self.scene
        top = float(sc.rec.priority[i].max())
        rate = float(sc.rec.sum_rate[:i + 1].max()) if i >= 0 else 0.0
        if top <= self.top and rate <= self.ceiling:
            return
        if top > self.top:
            self.top = sc.norm.vmax = top
        if rate > self.ceiling:
            self.ceiling = rate * 1.25
            sc.ins.set_ylim(0, self.ceiling)
        sc.fig.canvas.draw()
        sc.background = sc.fig.canvas.copy_from_bbox(sc.fig.bbox)


class Window:
    """A Tk window showing frames (``render_mode="human"``)."""

    def __init__(self, title: str) -> None:
        import os
        import tkinter

        if os.name != "nt" and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise RuntimeError("render_mode='human' needs a display (DISPLAY is not set): use 'rgb_array'")
        self.root = tkinter.Tk()
        self.root.title(f"uavsim: {title}")
        self.label = tkinter.Label(self.root)
        self.label.pack()
        self.photo = None

    def show(self, rgb: np.ndarray) -> None:
        from PIL import Image, ImageTk

        self.photo = ImageTk.PhotoImage(Image.fromarray(rgb))
        self.label.configure(image=self.photo)
        self.root.update()

    def close(self) -> None:
        self.root.destroy()
