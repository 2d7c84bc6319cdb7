"""x-y plots drawn in Rerun 2D views: axes, ticks, labels and a fixed data-to-canvas scale.

Rerun (0.41) time series views only plot against time, so the papers' x-y figures (friction
against velocity, 002 Figs. 6-8; cutting force against depth, 004 Fig. 8) are drawn as points in
a 2D view, with their own axes. A `PlotFrame` maps data in display units (mm/s, mm, N) to canvas
units: x as is, y times a scale chosen once so that the frame is about `ASPECT` times as wide as
it is high (a 2D view keeps a 1:1 canvas aspect, so mm and N would otherwise share one scale).
When data leave the frame it grows to the next tick, keeping its scale, so earlier points stay
where they are; the caller then re-logs the axes (`axes_archetypes`).

Rerun's 2D views have y pointing down: the canvas y is minus the scaled data y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ['ASPECT', 'PlotFrame', 'nice_step', 'nice_limits']

#: Width / height of a plot frame when it is first laid out.
ASPECT = 1.6
#: Ticks per axis (about).
TICKS = 6


def nice_step(span: float, ticks: int = TICKS) -> float:
    """A tick step of 1, 2 or 5 times a power of ten giving about ``ticks`` ticks over ``span``."""
    if not span > 0:
        return 1.0
    raw = span / ticks
    power = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if raw <= m * power * (1 + 1e-9):
            return m * power
    return 10.0 * power


def nice_limits(lo: float, hi: float, ticks: int = TICKS) -> tuple[float, float, float]:
    """(low, high, step): ``[lo, hi]`` widened to whole ticks of a nice step."""
    if not hi > lo:
        hi = lo + 1.0
    step = nice_step(hi - lo, ticks)
    return math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step, step


@dataclass
class PlotFrame:
    """Axes of one x-y plot in display units, and its fixed y scale on the canvas.

    Attributes:
        x_label: x axis title with its unit, e.g. ``v_s [mm/s]``.
        y_label: y axis title with its unit, e.g. ``F_f [N]``.
        x_lim: (low, high) of the x axis [display units].
        y_lim: (low, high) of the y axis [display units].
        symmetric: keep both axes symmetric about zero (friction loops).
        y_scale: canvas units per y unit, fixed at the first layout.
        version: incremented at each change of the limits (re-log the axes).

    """

    x_label: str
    y_label: str
    x_lim: tuple[float, float]
    y_lim: tuple[float, float]
    symmetric: bool = False
    y_scale: float = 0.0
    version: int = 0
    _steps: tuple[float, float] = field(default=(1.0, 1.0), repr=False)

    def __post_init__(self) -> None:
        """Round the limits to ticks and fix the y scale."""
        self._layout(self.x_lim, self.y_lim)
        if self.y_scale <= 0.0:
            (x0, x1), (y0, y1) = self.x_lim, self.y_lim
            self.y_scale = (x1 - x0) / (y1 - y0) / ASPECT

    def _layout(self, x_lim: tuple[float, float], y_lim: tuple[float, float]) -> None:
        if self.symmetric:
            x_half, y_half = max(abs(x_lim[0]), abs(x_lim[1])), max(abs(y_lim[0]), abs(y_lim[1]))
            x_lim, y_lim = (-x_half, x_half), (-y_half, y_half)
        x0, x1, sx = nice_limits(*x_lim)
        y0, y1, sy = nice_limits(*y_lim)
        self.x_lim, self.y_lim, self._steps = (x0, x1), (y0, y1), (sx, sy)

    def include(self, x: np.ndarray, y: np.ndarray) -> bool:
        """Grow the limits to hold the finite points ``(x, y)``; True when they changed."""
        ok = np.isfinite(x) & np.isfinite(y)
        if not ok.any():
            return False
        xs, ys = x[ok], y[ok]
        (x0, x1), (y0, y1) = self.x_lim, self.y_lim
        lo_x, hi_x = min(x0, float(xs.min())), max(x1, float(xs.max()))
        lo_y, hi_y = min(y0, float(ys.min())), max(y1, float(ys.max()))
        if (lo_x, hi_x, lo_y, hi_y) == (x0, x1, y0, y1):
            return False
        self._layout((lo_x, hi_x), (lo_y, hi_y))
        self.version += 1
        return True

    def canvas(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Canvas positions (N, 2) of data points in display units."""
        return np.column_stack((np.asarray(x, float), -self.y_scale * np.asarray(y, float)))

    def ticks(self) -> tuple[np.ndarray, np.ndarray]:
        """Tick values of the x and y axes [display units]."""
        out = []
        for (lo, hi), step in zip((self.x_lim, self.y_lim), self._steps, strict=True):
            n = int(round((hi - lo) / step))
            out.append(lo + step * np.arange(n + 1))
        return out[0], out[1]

    def axes_geometry(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(frame and zero lines, grid lines), each a list of canvas polylines."""
        (x0, x1), (y0, y1) = self.x_lim, self.y_lim
        xt, yt = self.ticks()

        def c(x: float, y: float) -> list[float]:
            return [x, -self.y_scale * y]

        frame = [np.array([c(x0, y0), c(x1, y0), c(x1, y1), c(x0, y1), c(x0, y0)])]
        if x0 < 0 < x1:
            frame.append(np.array([c(0.0, y0), c(0.0, y1)]))
        if y0 < 0 < y1:
            frame.append(np.array([c(x0, 0.0), c(x1, 0.0)]))
        grid = [np.array([c(x, y0), c(x, y1)]) for x in xt[1:-1] if abs(x) > 1e-12]
        grid += [np.array([c(x0, y), c(x1, y)]) for y in yt[1:-1] if abs(y) > 1e-12]
        return frame, grid

    def tick_labels(self) -> tuple[np.ndarray, list[str]]:
        """Canvas positions and texts of the tick labels and the two axis titles."""
        (x0, x1), (y0, y1) = self.x_lim, self.y_lim
        xt, yt = self.ticks()
        width, height = x1 - x0, self.y_scale * (y1 - y0)
        pos: list[list[float]] = []
        text: list[str] = []
        for x in xt:
            pos.append([x, -self.y_scale * y0 + 0.06 * height])
            text.append(_fmt(x, self._steps[0]))
        for y in yt:
            pos.append([x0 - 0.07 * width, -self.y_scale * y])
            text.append(_fmt(y, self._steps[1]))
        pos.append([x0 + 0.5 * width, -self.y_scale * y0 + 0.15 * height])
        text.append(self.x_label)
        pos.append([x0 + 0.05 * width, -self.y_scale * y1 - 0.13 * height])
        text.append(self.y_label)
        # two unlabelled corners a margin outside everything: the view frames the whole plot
        # (the top margin is larger: Rerun's 2D view draws under its title bar)
        pos += [[x0 - 0.14 * width, -self.y_scale * y1 - 0.36 * height],
                [x1 + 0.06 * width, -self.y_scale * y0 + 0.22 * height]]
        text += ['', '']
        return np.array(pos), text

    def legend_positions(self, n: int) -> np.ndarray:
        """Canvas positions of ``n`` legend entries in a row above the frame, on its right."""
        (x0, x1), (_, y1) = self.x_lim, self.y_lim
        width, height = x1 - x0, self.y_scale * (self.y_lim[1] - self.y_lim[0])
        return np.array([[x0 + (0.95 - 0.22 * (n - 1 - i)) * width,
                          -self.y_scale * y1 - 0.14 * height]
                         for i in range(n)])


def _fmt(value: float, step: float) -> str:
    digits = max(0, -math.floor(math.log10(step) + 1e-9)) if step < 1 else 0
    text = f'{value:.{digits}f}'
    return '0' if text.strip('-0.') == '' else text
