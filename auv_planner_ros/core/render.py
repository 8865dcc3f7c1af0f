"""Terrain and path figures (matplotlib, Agg): one look for the CLI, the benchmark and the demo.

The terrain is drawn in cell units with ``origin='lower'`` so that +y points up, as in the
``map`` frame (row 0 at the bottom, like an OccupancyGrid in RViz). Relief is hillshaded with
``matplotlib.colors.LightSource`` (light from the north-west) over a bathymetric colour map;
unsafe cells (``elevation > tau``) get a translucent red tint and a thin outline, so what a
planner must avoid is visible at a glance. Figures are built on the Agg canvas directly (no
pyplot), so rendering never changes the caller's matplotlib backend.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import matplotlib
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LightSource
from matplotlib.figure import Figure
import numpy as np

from .terrain import Terrain

__all__ = ['render_terrain', 'draw_terrain', 'draw_path', 'draw_endpoints', 'PATH_COLOURS']

PATH_COLOURS = ('#ffd400', '#00e5ff', '#ff4fd8', '#7CFC00', '#ff8c00', '#ffffff', '#1e90ff',
                '#ff1744', '#b388ff', '#00c853', '#ffab40', '#18ffff', '#eeff41')
_UNSAFE_RGBA = (0.85, 0.1, 0.1, 0.38)


def draw_terrain(ax: Axes, terrain: Terrain, *, hillshade: bool = True,
                 tint_unsafe: bool = True, cmap: str = 'gist_earth') -> None:
    """Hillshaded elevation with unsafe cells tinted, in cell coordinates (x right, y up)."""
    z = terrain.elevation
    h, w = z.shape
    extent = (-0.5, w - 0.5, -0.5, h - 0.5)
    colours = matplotlib.colormaps[cmap]
    if hillshade and np.ptp(z) > 0:
        # Vertical exaggeration scaled to the grid size so small and large maps shade alike.
        ls = LightSource(azdeg=315, altdeg=45)
        rgb = ls.shade(z, cmap=colours, blend_mode='soft', vert_exag=0.06 * max(h, w),
                       vmin=-0.15, vmax=1.0)
    else:
        rgb = colours((z + 0.15) / 1.15)
    ax.imshow(rgb, origin='lower', extent=extent, interpolation='antialiased')
    if tint_unsafe and terrain.unsafe.any():
        tint = np.zeros((h, w, 4))
        tint[terrain.unsafe] = _UNSAFE_RGBA
        ax.imshow(tint, origin='lower', extent=extent, interpolation='nearest')
        if min(h, w) >= 8:
            ax.contour(np.arange(w), np.arange(h), terrain.unsafe.astype(np.float32),
                       levels=[0.5], colors=['#6b0000'], linewidths=0.4)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect('equal')
    ax.set_xlabel('x (cells)')
    ax.set_ylabel('y (cells)')


def draw_path(ax: Axes, path: np.ndarray, label: str = '', *, colour: str | None = None,
              linewidth: float = 1.6, **kwargs: Any) -> None:
    """A path (N, 2) of [x, y] as a line with a dark outline so it reads on any terrain."""
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        return
    ax.plot(p[:, 0], p[:, 1], color='black', linewidth=linewidth + 1.4, alpha=0.6,
            solid_capstyle='round', zorder=3)
    ax.plot(p[:, 0], p[:, 1], color=colour, linewidth=linewidth, label=label or None,
            solid_capstyle='round', zorder=4, **kwargs)


def draw_endpoints(ax: Axes, start: Sequence[float] | None, goal: Sequence[float] | None) -> None:
    """Start (green circle) and goal (red star) markers; each one point or an (n, 2) array."""
    if start is not None:
        pts = np.atleast_2d(np.asarray(start, dtype=np.float64))
        ax.plot(pts[:, 0], pts[:, 1], 'o', color='#00e676', markeredgecolor='black',
                markersize=9, zorder=5, label='start', linestyle='none')
    if goal is not None:
        pts = np.atleast_2d(np.asarray(goal, dtype=np.float64))
        ax.plot(pts[:, 0], pts[:, 1], '*', color='#ff1744', markeredgecolor='black',
                markersize=14, zorder=5, label='goal', linestyle='none')


def render_terrain(terrain: Terrain, out_png: str | os.PathLike,
                   paths: Iterable[tuple[str, np.ndarray]] = (), title: str = '', *,
                   start: Sequence[float] | None = None, goal: Sequence[float] | None = None,
                   mark_endpoints: bool = True, size_in: float = 8.0, dpi: int = 120) -> Path:
    """Write a PNG of the terrain with optional labelled paths and start/goal markers.

    ``start``/``goal`` default to the first path's ends (``mark_endpoints=False``: no markers
    unless given). Returns the written path.
    """
    paths = [(str(lbl), np.asarray(p, dtype=np.float64)) for lbl, p in paths]
    if mark_endpoints and paths and len(paths[0][1]):
        start = paths[0][1][0] if start is None else start
        goal = paths[0][1][-1] if goal is None else goal
    aspect = terrain.height / terrain.width
    if aspect <= 1:
        figsize = (size_in, size_in * aspect + 0.6)
    else:
        figsize = (size_in / aspect + 0.8, size_in)
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw_terrain(ax, terrain)
    for i, (label, p) in enumerate(paths):
        draw_path(ax, p, label, colour=PATH_COLOURS[i % len(PATH_COLOURS)])
    draw_endpoints(ax, start, goal)
    if title or terrain.name:
        ax.set_title(title or f'{terrain.name} (unsafe {terrain.unsafe.mean():.1%}, '
                              f'tau {terrain.tau:.2f})')
    if paths or start is not None or goal is not None:
        ax.legend(loc='upper right', fontsize=8, framealpha=0.8)
    fig.tight_layout()
    out = Path(out_png)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out
