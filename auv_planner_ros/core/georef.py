"""Georeferencing: a source grid on the Earth, its local metric projection, geographic output.

A :class:`GeoGrid` is what a bathymetry reader returns: seabed heights in metres (up positive,
NaN where the file has no data) on the source's own grid, its CRS and the affine from a cell
index ``(col, row)`` (cell centres) to CRS coordinates. :func:`to_metric` turns it into the
square-celled metric grid the planners need:

- a geographic source (longitude/latitude degrees) is reprojected with pyproj to a local
  projection centred on the tile (``projection``): ``'laea'`` (default) the Lambert azimuthal
  equal-area projection at the tile centre: areas are exact (so unsafe fractions are true
  shares of seabed) and its radial scale ``1 - (r/R)^2/8`` and tangential scale
  ``1 + (r/R)^2/8`` partly cancel along any line, so straight-line lengths across the whole
  shipped 25 x 25 degree tile stay within 0.5 % of the geodesic (``docs/etopo/distances.py``);
  ``'aeqd'`` the azimuthal equidistant projection (distances from the centre exact, tangential
  scale ``1 + (r/R)^2/6``: 0.8 % along the shipped tile's edges); ``'tmerc'`` a transverse
  Mercator on the centre meridian; ``'utm'`` the UTM zone of the centre (EPSG 326xx/327xx); or
  any CRS string pyproj reads, e.g. ``'EPSG:32725'``;
- a projected source keeps its CRS, and is only resampled when its cells are not square and
  north-up or another ``resolution`` is asked for;
- the target grid covers the whole source tile (the bounding box of its projected outline)
  with square cells of ``resolution`` metres, default the finest metric spacing of the source
  (for a geographic grid the longitude spacing at the tile's highest latitude); values are
  bilinear in the source cells, and target cells outside the tile are NaN (the loaders make
  them unsafe: nobody surveyed them).

Row 0 of the result is its southern edge (northing grows with the row), as the package's grid
contract wants (``y`` = row); the geotransform is ``(res, 0, x0, 0, res, y0)``.

Geographic output: :func:`path_feature` / :func:`write_geojson` (a GeoJSON FeatureCollection of
LineStrings in WGS84 longitude/latitude, RFC 7946) and :func:`write_waypoints` (``lat,lon,depth``
CSV rows).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy import ndimage

from .errors import MapFormatError
from .geometry import path_length

__all__ = ['GeoGrid', 'MetricGrid', 'PROJECTIONS', 'WGS84', 'MAX_CELLS', 'transformer',
           'local_crs', 'finest_spacing', 'to_metric', 'check_cells', 'path_feature',
           'plan_feature', 'write_geojson', 'write_waypoints', 'read_geojson_lines',
           'DEFAULT_SPEED']

# m/s: the vehicle model's default largest surge (core.vehicle), for a plan's duration.
DEFAULT_SPEED = 1.0

WGS84 = 'EPSG:4326'
PROJECTIONS = ('laea', 'aeqd', 'tmerc', 'utm')
# Largest grid any loader builds (cells): 4096 x 4096 float64 fields are 128 MB each, and a
# terrain holds several (elevation, gradient x/y, clearance). Loaders take ``max_cells``.
MAX_CELLS = 4096 * 4096

Affine = tuple[float, float, float, float, float, float]


def check_cells(path: str | os.PathLike, shape: Sequence[int], max_cells: int,
                what: str = 'grid') -> None:
    """Refuse a declared size above ``max_cells`` before anything that size is allocated."""
    dims = [int(v) for v in shape]
    n = math.prod(dims)
    if n > max_cells:
        size = ' x '.join(str(v) for v in dims)
        raise MapFormatError(f'{path}: {what} of {size} = {n} cells exceeds the limit of '
                             f'{max_cells} cells (option max_cells)')


@dataclass(frozen=True)
class GeoGrid:
    """Seabed heights (m, up positive, NaN = no data) on a source grid with its CRS.

    ``transform`` maps a cell index ``(col, row)`` (the cell's centre) to CRS coordinates:
    ``x = a col + b row + c``, ``y = d col + e row + f`` (x = longitude for geographic CRSs).
    """

    values: np.ndarray
    crs: str
    transform: Affine
    source: str
    meta: dict[str, float] = field(default_factory=dict)

    @property
    def geographic(self) -> bool:
        return _crs(self.crs).is_geographic


@dataclass(frozen=True)
class MetricGrid:
    """Heights on square metric cells, row 0 south; NaN outside the source tile."""

    values: np.ndarray
    crs: str
    geotransform: Affine
    resolution: float

    @property
    def origin(self) -> tuple[float, float]:
        """CRS coordinates of cell (0, 0)'s centre."""
        return self.geotransform[2], self.geotransform[5]


@lru_cache(maxsize=64)
def _crs(text: str):
    from pyproj import CRS
    return CRS.from_user_input(text)


@lru_cache(maxsize=64)
def transformer(src: str, dst: str):
    """A cached pyproj Transformer between two CRS strings, in (x, y) = (lon, lat) order."""
    from pyproj import Transformer
    return Transformer.from_crs(_crs(src), _crs(dst), always_xy=True)


# ------------------------------------------------------------------------ the local projection
def local_crs(lon: float, lat: float, projection: str = 'laea') -> str:
    """The CRS string of the local metric projection centred at ``(lon, lat)`` degrees."""
    if projection == 'laea':
        return f'+proj=laea +lat_0={lat:.10g} +lon_0={lon:.10g} +datum=WGS84 +units=m +no_defs'
    if projection == 'aeqd':
        return f'+proj=aeqd +lat_0={lat:.10g} +lon_0={lon:.10g} +datum=WGS84 +units=m +no_defs'
    if projection == 'tmerc':
        return (f'+proj=tmerc +lat_0={lat:.10g} +lon_0={lon:.10g} +k=1 +datum=WGS84 '
                '+units=m +no_defs')
    if projection == 'utm':
        zone = int((((lon + 180.0) % 360.0) // 6.0) + 1)
        return f'EPSG:{32600 + zone if lat >= 0 else 32700 + zone}'
    try:
        c = _crs(projection)
    except Exception as e:  # pyproj raises its own CRSError for unreadable strings
        raise ValueError(f'projection must be one of {", ".join(PROJECTIONS)} or a CRS '
                         f'string pyproj reads; {projection!r}: {e}') from None
    if c.is_geographic:
        raise ValueError(f'projection {projection!r} is geographic (degrees); planning needs '
                         'a metric projection')
    return projection


def _apply(t: Affine, cols: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b, c, d, e, f = t
    return a * cols + b * rows + c, d * cols + e * rows + f


def _invert(t: Affine, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b, c, d, e, f = t
    det = a * e - b * d
    u, v = x - c, y - f
    return (e * u - b * v) / det, (a * v - d * u) / det


def _edges(t: Affine, shape: tuple[int, int], n: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """CRS coordinates of densely sampled points on the outer cell edges of the grid."""
    h, w = shape
    along_c = np.linspace(-0.5, w - 0.5, n)
    along_r = np.linspace(-0.5, h - 0.5, n)
    cs = np.concatenate([np.full(n, -0.5), np.full(n, w - 0.5), along_c, along_c])
    rs = np.concatenate([along_r, along_r, np.full(n, -0.5), np.full(n, h - 0.5)])
    return _apply(t, cs, rs)


def _check_geographic(grid: GeoGrid) -> tuple[float, float]:
    """Refuse tiles a local projection cannot hold; returns the tile centre (lon, lat)."""
    a, b, _, d, e, _ = grid.transform
    if b != 0.0 or d != 0.0:
        raise MapFormatError(f'{grid.source}: rotated longitude/latitude grids are not '
                             'supported')
    lon, lat = _edges(grid.transform, grid.values.shape)
    lat_lo, lat_hi = float(lat.min()), float(lat.max())
    lon_lo, lon_hi = float(lon.min()), float(lon.max())
    if lat_lo <= -90.0 + 1e-9 or lat_hi >= 90.0 - 1e-9:
        raise MapFormatError(f'{grid.source}: the tile reaches a pole (latitudes '
                             f'{lat_lo:.4f} to {lat_hi:.4f}); a local metric projection cannot '
                             'hold it: cut the tile short of the pole')
    if lon_hi - lon_lo > 180.0:
        raise MapFormatError(f'{grid.source}: the tile spans {lon_hi - lon_lo:.1f} degrees of '
                             'longitude; a local metric projection holds at most 180')
    return 0.5 * (lon_lo + lon_hi), 0.5 * (lat_lo + lat_hi)


def finest_spacing(grid: GeoGrid) -> float:
    """The smallest metric cell spacing of the source grid (m)."""
    a, b, _, d, e, _ = grid.transform
    if not grid.geographic:
        return float(min(math.hypot(a, d), math.hypot(b, e)))
    from pyproj import Geod
    h, w = grid.values.shape
    rows = np.arange(h, dtype=np.float64)
    lon, lat = _apply(grid.transform, np.zeros(h), rows)
    geod = Geod(ellps='WGS84')
    _, _, dx = geod.inv(lon, lat, lon + a, lat)
    _, _, dy = geod.inv(lon, lat, lon, np.clip(lat + e, -90.0, 90.0))
    return float(min(np.min(dx), np.min(dy)))


def _fill_holes(values: np.ndarray) -> np.ndarray:
    """NaN cells inside the tile take their nearest valid neighbour's height."""
    bad = ~np.isfinite(values)
    if not bad.any():
        return values
    _, (ir, ic) = ndimage.distance_transform_edt(bad, return_indices=True)
    return values[ir, ic]


def to_metric(grid: GeoGrid, *, resolution: float | None = None, projection: str = 'laea',
              max_cells: int = MAX_CELLS) -> MetricGrid:
    """The grid on square metric cells (see the module docstring for the rules)."""
    h, w = grid.values.shape
    valid = np.isfinite(grid.values)
    if not valid.any():
        raise MapFormatError(f'{grid.source}: every cell is a fill value (no data)')
    if resolution is not None and not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f'resolution must be a positive number of metres, got {resolution}')
    if grid.geographic:
        lon_c, lat_c = _check_geographic(grid)
        dst = local_crs(lon_c, lat_c, projection)
    else:
        dst = grid.crs
        a, b, _, d, e, _ = grid.transform
        if b == 0.0 and d == 0.0 and a > 0 and abs(a - abs(e)) <= 1e-9 * a and \
                resolution in (None, a):
            # Square north-up cells already: keep them, only put row 0 in the south.
            z = grid.values if e > 0 else grid.values[::-1]
            y0 = grid.transform[5] if e > 0 else grid.transform[5] + e * (h - 1)
            gt = (a, 0.0, grid.transform[2], 0.0, a, y0)
            return MetricGrid(np.ascontiguousarray(z, dtype=np.float64), dst, gt, float(a))
    res = float(resolution) if resolution is not None else finest_spacing(grid)
    ex, ey = _edges(grid.transform, (h, w))
    if grid.geographic:
        ex, ey = transformer(grid.crs, dst).transform(ex, ey)
    x_lo, x_hi = float(np.min(ex)), float(np.max(ex))
    y_lo, y_hi = float(np.min(ey)), float(np.max(ey))
    if not all(math.isfinite(v) for v in (x_lo, x_hi, y_lo, y_hi)):
        raise MapFormatError(f'{grid.source}: the tile does not project into {dst}')
    nw = max(2, int(math.ceil((x_hi - x_lo) / res - 1e-9)))
    nh = max(2, int(math.ceil((y_hi - y_lo) / res - 1e-9)))
    check_cells(grid.source, (nh, nw), max_cells, f'the metric grid at {res:g} m')
    x0 = 0.5 * (x_lo + x_hi) - 0.5 * (nw - 1) * res
    y0 = 0.5 * (y_lo + y_hi) - 0.5 * (nh - 1) * res
    gt = (res, 0.0, x0, 0.0, res, y0)
    out = _resample(grid, dst, gt, (nh, nw))
    return MetricGrid(out, dst, gt, res)


def _resample(grid: GeoGrid, dst: str, gt: Affine, shape: tuple[int, int]) -> np.ndarray:
    """Bilinear values of the source at the centres of the target cells, row by row block."""
    h, w = grid.values.shape
    src = _fill_holes(grid.values)
    out = np.empty(shape, dtype=np.float64)
    cols = np.arange(shape[1], dtype=np.float64)
    step = max(1, 1_000_000 // shape[1])  # bounded temporary arrays on large grids
    to_src = transformer(dst, grid.crs) if grid.geographic else None
    lon_base = _apply(grid.transform, np.array([-0.5]), np.array([0.0]))[0][0] \
        if grid.geographic else 0.0
    a = grid.transform[0]
    for r0 in range(0, shape[0], step):
        rows = np.arange(r0, min(shape[0], r0 + step), dtype=np.float64)
        cc, rr = np.meshgrid(cols, rows)
        x, y = _apply(gt, cc, rr)
        if to_src is not None:
            x, y = to_src.transform(x, y)
            x = np.asarray(x)
            y = np.asarray(y)
            # Longitudes come back in [-180, 180); the source may count 0..360 (or descend).
            if a > 0:
                x = lon_base + np.mod(x - lon_base, 360.0)
            else:
                x = lon_base - np.mod(lon_base - x, 360.0)
        fc, fr = _invert(grid.transform, x, y)
        inside = (fc >= -0.5) & (fc <= w - 0.5) & (fr >= -0.5) & (fr <= h - 0.5)
        vals = ndimage.map_coordinates(src, [np.clip(fr, 0, h - 1), np.clip(fc, 0, w - 1)],
                                       order=1, mode='nearest')
        vals[~inside] = np.nan
        out[r0:r0 + len(rows)] = vals
    return out


# ------------------------------------------------------------------------ geographic output
def path_feature(terrain: Any, path: np.ndarray, **properties: Any) -> dict[str, Any]:
    """A GeoJSON Feature: the grid path as a WGS84 LineString, ``properties`` attached.

    ``length_m`` (the path's length on the metric grid) is added when not given.
    """
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    lonlat = terrain.to_geographic(p)
    props = dict(properties)
    if 'length_m' not in props:
        props['length_m'] = path_length(p) * terrain.resolution
    coords = [[round(float(lo), 9), round(float(la), 9)] for lo, la in lonlat]
    if len(coords) == 1:
        coords = coords * 2  # a LineString needs two positions
    return {'type': 'Feature', 'geometry': {'type': 'LineString', 'coordinates': coords},
            'properties': props}


def plan_feature(terrain: Any, path: np.ndarray, *, planner: str, success: bool,
                 speed: float = DEFAULT_SPEED, **extra: Any) -> dict[str, Any]:
    """:func:`path_feature` of a plan: planner, success, length (m), duration (s) at ``speed``."""
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    length = path_length(p) * terrain.resolution
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f'speed must be a positive number of m/s, got {speed}')
    return path_feature(terrain, p, planner=planner, success=bool(success), length_m=length,
                        duration_s=length / speed, speed_mps=speed, crs=terrain.crs, **extra)


def write_geojson(path: str | os.PathLike, features: Iterable[dict[str, Any]],
                  **collection_properties: Any) -> Path:
    """Write a FeatureCollection (RFC 7946: WGS84 longitude, latitude) and return its path."""
    doc: dict[str, Any] = {'type': 'FeatureCollection', 'features': list(features)}
    if collection_properties:
        doc['properties'] = collection_properties
    p = Path(path)
    p.write_text(json.dumps(doc, allow_nan=False) + "\n", encoding="utf-8")
    return p


def read_geojson_lines(path: str | os.PathLike) -> list[np.ndarray]:
    """The LineString coordinates ((N, 2) longitude, latitude) of a GeoJSON file, in order."""
    doc = json.loads(Path(path).read_text(encoding='utf-8'))
    feats = doc['features'] if doc.get('type') == 'FeatureCollection' else [doc]
    return [np.asarray(f['geometry']['coordinates'], dtype=np.float64) for f in feats
            if f.get('geometry', {}).get('type') == 'LineString']


def write_waypoints(path: str | os.PathLike, terrain: Any, points: np.ndarray,
                    depth: float) -> Path:
    """``lat,lon,depth`` CSV (degrees WGS84, metres below the surface), one row per point."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    lonlat = terrain.to_geographic(p)
    out = Path(path)
    with open(out, 'w', encoding='utf-8') as f:
        f.write('lat,lon,depth\n')
        for lo, la in lonlat:
            f.write(f'{la:.9f},{lo:.9f},{depth:.2f}\n')
    return out
