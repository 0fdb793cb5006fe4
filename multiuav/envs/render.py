"""Top-down frames: building heights, DUs and sector boresights, trajectories coloured by band,
radio failures, destinations. matplotlib (Agg) only; the city layer is drawn once per env."""

from __future__ import annotations

import contextlib
import os
import warnings

import numpy as np
from numpy.typing import NDArray

from multiuav.config import Scenario
from multiuav.physics.scene import scene_of

__all__ = ["BAND_COLOURS", "Renderer"]

BAND_COLOURS = ("tab:blue", "tab:orange")  # sub-6, mmWave


class Renderer:
    def __init__(self, scenario: Scenario, size_px: int = 640) -> None:
        self.scenario = scenario
        self.size_px = size_px
        self._fig = None
        self._human = None

    def _setup(self):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        s = self.scenario
        dpi = 100
        fig = Figure(figsize=(self.size_px / dpi, self.size_px / dpi), dpi=dpi)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.08, 0.07, 0.9, 0.88))
        res = max(s.area.x_max_m, s.area.y_max_m) / 400.0
        xs = np.arange(0.0, s.area.x_max_m + res, res)
        ys = np.arange(0.0, s.area.y_max_m + res, res)
        gx, gy = np.meshgrid(xs, ys, indexing="xy")
        scene = scene_of(s)
        heights = scene.city.height_at(gx, gy)
        ax.imshow(heights, origin="lower", extent=(0, s.area.x_max_m, 0, s.area.y_max_m),
                  cmap="Greys", vmin=0, vmax=max(s.city.max_height_m, 1.0) * 1.3)
        du = scene.du_xyz
        az = np.radians(scene.sector_az_deg)
        arrow = 0.05 * max(s.area.x_max_m, s.area.y_max_m)
        ax.plot(du[:, 0], du[:, 1], "^", color="red", markeredgecolor="black", markersize=8)
        for d in range(len(du)):
            for a in az[d]:
                ax.plot([du[d, 0], du[d, 0] + arrow * np.cos(a)],
                        [du[d, 1], du[d, 1] + arrow * np.sin(a)], color="red", lw=1)
        ax.set_xlim(0, s.area.x_max_m)
        ax.set_ylim(0, s.area.y_max_m)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        self._fig, self._ax = fig, ax
        self._static = set(ax.get_children())

    def frame(self, history: list, dest_m: NDArray, step_m: float, origin_m: NDArray,
              title: str) -> NDArray:
        """(H, W, 3) uint8 frame of the episode so far."""
        from matplotlib.collections import LineCollection

        if self._fig is None:
            self._setup()
        ax = self._ax
        for artist in list(ax.get_children()):
            if artist not in self._static and hasattr(artist, "remove") and artist.axes is ax:
                with contextlib.suppress(NotImplementedError, ValueError):
                    artist.remove()
        positions = np.stack([h[0] for h in history]) * step_m + origin_m  # (T, N, 3)
        bands = np.stack([h[1] for h in history])  # (T, N)
        failures = np.stack([h[2] for h in history])
        for u in range(positions.shape[1]):
            xy = positions[:, u, :2]
            if len(xy) > 1:
                segments = np.stack([xy[:-1], xy[1:]], axis=1)  # (T-1, 2, 2)
                colours = [BAND_COLOURS[b] for b in bands[1:, u]]
                ax.add_collection(LineCollection(segments, colors=colours, linewidths=2))
            fail = failures[:, u]
            ax.plot(xy[fail, 0], xy[fail, 1], "x", color="crimson", markersize=5)
            ax.plot(xy[-1, 0], xy[-1, 1], "o", color=BAND_COLOURS[bands[-1, u]],
                    markeredgecolor="black", markersize=7)
            ax.plot(dest_m[u, 0], dest_m[u, 1], "*", color="gold", markeredgecolor="black",
                    markersize=13)
        ax.plot([], [], color=BAND_COLOURS[0], lw=2, label="sub-6 GHz")
        ax.plot([], [], color=BAND_COLOURS[1], lw=2, label="mmWave")
        ax.plot([], [], "x", color="crimson", label="radio failure")
        ax.plot([], [], "*", color="gold", markeredgecolor="black", label="destination")
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title(title, fontsize=10)
        self._fig.canvas.draw()
        return np.asarray(self._fig.canvas.buffer_rgba())[..., :3].copy()

    def show(self, frame: NDArray) -> None:
        """Display a frame in a window when a display exists (``render_mode="human"``)."""
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            warnings.warn("render_mode='human' needs a display; none found (no $DISPLAY)",
                          stacklevel=3)
            return
        import matplotlib.pyplot as plt

        if self._human is None:
            plt.ion()
            _, ax = plt.subplots()
            self._human = ax.imshow(frame)
            ax.set_axis_off()
        else:
            self._human.set_data(frame)
        plt.pause(0.001)

    def close(self) -> None:
        if self._human is not None:
            import matplotlib.pyplot as plt

            plt.close(self._human.figure)
            self._human = None
        self._fig = None
