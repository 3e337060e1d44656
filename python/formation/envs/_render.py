"""`render_mode="rgb_array"`: the robots' recent trails, drawn with matplotlib's Agg canvas."""

from __future__ import annotations

from typing import Any

import numpy as np

TRAIL = 512  # positions kept per robot
SAMPLE_S = 0.02  # one kept position per this much simulated time [s]
SIZE_IN, DPI = 4.0, 100  # a 400 x 400 px frame


class Trails:
    """A ring of the last `TRAIL` positions of every robot, sampled every `SAMPLE_S` seconds."""

    def __init__(self, robots: int, dt: float, highlight: set[int]) -> None:
        self.xy = np.full((TRAIL, robots, 2), np.nan)
        self.count = 0
        self.next = 0  # the next step to keep
        self.every = max(1, round(SAMPLE_S / dt))
        self.highlight = highlight
        self._fig: Any = None

    def record(self, sim: Any, k: int) -> None:
        """Keeps the positions of step `k` if `SAMPLE_S` passed since the last kept ones."""
        if k < self.next:
            return
        self.next = k + self.every
        states = np.frombuffer(sim.states_bytes(), dtype="<f8").reshape(-1, 7)
        self.xy[self.count % TRAIL] = states[:, :2]
        self.count += 1

    def frame(self) -> np.ndarray:
        """The trails so far as an (H, W, 3) uint8 image; the learning robots in red."""
        fig, ax = self._figure()
        ax.clear()
        n = min(self.count, TRAIL)
        order = (np.arange(n) + self.count - n) % TRAIL
        xy = self.xy[order]
        for i in range(xy.shape[1]):
            colour = "tab:red" if i in self.highlight else ("black" if i == 0 else "tab:blue")
            ax.plot(xy[:, i, 0], xy[:, i, 1], color=colour, linewidth=1.0)
            if n:
                ax.plot(xy[-1, i, 0], xy[-1, i, 1], "o", color=colour, markersize=4)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [px]")
        ax.set_ylabel("y [px]")
        fig.canvas.draw()
        return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()

    def _figure(self) -> tuple[Any, Any]:
        """The figure and axes, made on the first frame (matplotlib is imported only then)."""
        if self._fig is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            fig = Figure(figsize=(SIZE_IN, SIZE_IN), dpi=DPI, layout="tight")
            FigureCanvasAgg(fig)
            self._fig = (fig, fig.add_subplot())
        return self._fig
