"""The elevation grid every planner works on.

Coordinates (the package contract): a grid point is ``(x, y)`` in cell units, x = column,
y = row; cell ``(row, col)`` has its centre at ``x = col, y = row``; the nearest cell of a point
is ``(floor(y + 0.5), floor(x + 0.5))``. Arrays are indexed ``elevation[row, col]``, row 0 first,
like ``nav_msgs/OccupancyGrid.data``. World metres: ``world = origin + resolution * (x, y)``.

Georeferenced terrains (read from NetCDF, GeoTIFF or the ETOPO layout, see ``core.bathymetry``)
also carry ``crs`` (a coordinate reference system string pyproj reads, metric and
east/north) and ``geotransform``: the affine ``(a, b, c, d, e, f)`` from a grid point to CRS
coordinates, ``E = a x + b y + c``, ``N = d x + e y + f`` (cell centres, as above). The map
frame of such a terrain is the CRS itself unless its ``origin`` was moved: the loaders set
``origin`` to the CRS coordinates of cell (0, 0). :meth:`Terrain.to_geographic` /
:meth:`Terrain.from_geographic` convert grid points to and from WGS84 longitude/latitude.
"""
from __future__ import annotations

import copy
from functools import cached_property
from typing import Sequence

import numpy as np
from scipy import ndimage

from .errors import TerrainError

__all__ = ['Terrain', 'ELEVATION_DTYPE', 'as_elevation', 'above']

# One float32 grid per map: half the bytes of float64, and elevations in [0, 1] keep seven
# significant digits. The unsafe mask is the one thing the narrowing must not move (below).
ELEVATION_DTYPE = np.float32


def above(z: np.ndarray, tau: float) -> np.ndarray:
    """``z > tau`` compared in float64, whatever ``z``'s dtype: numpy would otherwise compare a
    float32 grid with float32(tau), and float32(0.6) > 0.6 puts a 0.6 cell on the other side."""
    return np.greater(z, np.float64(tau))


def as_elevation(z: np.ndarray, tau: float) -> np.ndarray:
    """``z`` as the float32 grid a :class:`Terrain` keeps, with the unsafe mask of ``z``.

    Rounding to float32 can carry a value across ``tau`` (0.6 rounds up to 0.6000000238); such
    cells are moved one float32 step back to their own side, so ``above(result, tau)`` is
    exactly ``above(z, tau)`` for every input (OccupancyGrid values k/100, MovingAI 0/1, metric
    bathymetry normalised to [0, 1]) and a terrain rebuilt from the stored grid keeps its mask.
    """
    if z.dtype == ELEVATION_DTYPE:
        return z
    out = z.astype(ELEVATION_DTYPE)
    want = above(z, tau)
    flip = above(out, tau) != want
    if flip.any():
        out[flip] = np.nextafter(out[flip], np.where(want[flip], np.float32(np.inf),
                                                     np.float32(-np.inf)))
    return out


def _check_values(z: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(z)):
        bad = int(np.count_nonzero(~np.isfinite(z)))
        raise TerrainError(f'{what} has {bad} non-finite (NaN or inf) cells')
    if z.size and (z.min() < 0.0 or z.max() > 1.0):
        raise TerrainError(f'{what} must lie in [0, 1], got [{z.min():.6g}, {z.max():.6g}]')


class Terrain:
    """Normalised seabed elevation ``Z`` in [0, 1]; cells with ``Z > tau`` are unsafe.

    ``elevation`` is float32 (:func:`as_elevation`: the unsafe mask is exactly that of the
    values given); derived fields (gradient and clearance in float32, the unsafe mask as bool
    and as a uint8 view of the same bytes) are computed once, lazily, and cached: the grid is
    immutable after construction. A terrain made :meth:`from_codes` (an OccupancyGrid's
    cells) computes its elevation lazily too. Paths and points stay float64.
    """

    def __init__(self, elevation: np.ndarray, tau: float = 0.6, resolution: float = 1.0,
                 origin: Sequence[float] = (0.0, 0.0), *, name: str = '',
                 crs: str | None = None, geotransform: Sequence[float] | None = None,
                 operating_depth: float | None = None) -> None:
        if np.iscomplexobj(elevation):
            raise TerrainError('elevation must be real; got a complex array')
        z = np.asarray(elevation)
        if z.dtype != np.float32:
            z = np.asarray(z, dtype=np.float64)
        _check_values(z, 'elevation')
        self._setup(z.shape, tau, resolution, origin, name=name, crs=crs,
                    geotransform=geotransform, operating_depth=operating_depth)
        z = np.ascontiguousarray(as_elevation(z, self.tau))
        z.setflags(write=False)
        self._elevation: np.ndarray | None = z
        self._codes: np.ndarray | None = None
        self._table: np.ndarray | None = None

    def _setup(self, shape: tuple[int, ...], tau: float, resolution: float,
               origin: Sequence[float], *, name: str, crs: str | None,
               geotransform: Sequence[float] | None, operating_depth: float | None) -> None:
        if len(shape) != 2:
            raise TerrainError(f'elevation must be a 2-D (H, W) array, got shape {shape}')
        if shape[0] < 2 or shape[1] < 2:
            raise TerrainError(f'elevation must be at least 2 x 2, got {shape}')
        self._shape = (int(shape[0]), int(shape[1]))
        tau = float(tau)
        if not (0.0 < tau < 1.0) or not np.isfinite(tau):
            raise TerrainError(f'tau must lie in (0, 1), got {tau}')
        resolution = float(resolution)
        if not np.isfinite(resolution) or resolution <= 0.0:
            raise TerrainError(f'resolution must be a positive number of metres, got {resolution}')
        ox, oy = (float(v) for v in origin)
        if not (np.isfinite(ox) and np.isfinite(oy)):
            raise TerrainError(f'origin must be finite, got {origin}')
        self.tau = tau
        self.resolution = resolution
        self.origin = (ox, oy)
        self.name = name
        if (crs is None) != (geotransform is None):
            raise TerrainError('crs and geotransform come together (both or neither)')
        gt = None
        if geotransform is not None:
            gt = tuple(float(v) for v in geotransform)
            if len(gt) != 6 or not all(np.isfinite(gt)) or gt[0] * gt[4] - gt[1] * gt[3] == 0:
                raise TerrainError(f'geotransform must be 6 finite numbers of an invertible '
                                   f'affine (a, b, c, d, e, f), got {geotransform}')
        self.crs = crs
        self.geotransform = gt
        self.operating_depth = None if operating_depth is None else float(operating_depth)

    @classmethod
    def from_codes(cls, codes: np.ndarray, table: np.ndarray, tau: float, *,
                   resolution: float = 1.0, origin: Sequence[float] = (0.0, 0.0),
                   name: str = '') -> 'Terrain':
        """A terrain whose elevation is ``table[codes]``: (H, W) uint8 codes (an
        OccupancyGrid's cells) and 256 float32 elevations, NaN for a code that must not occur
        (:class:`TerrainError` naming the first such cell, its ``first`` and ``count``).

        The terrain keeps the codes (one byte a cell, copied) and its unsafe mask; the float32
        elevation (four bytes a cell) is computed when something first reads it, which the
        one-shot grid planners never do. Both passes are compiled and release the interpreter
        lock. ``table`` must be in :func:`as_elevation`'s form for this ``tau``.
        """
        from .map_kernels import copy_codes_and_mask
        c = np.ascontiguousarray(codes)
        t = np.ascontiguousarray(table, dtype=ELEVATION_DTYPE)
        if c.dtype != np.uint8 or t.shape != (256,):
            raise TerrainError('from_codes takes (H, W) uint8 codes and 256 float32 elevations')
        _check_values(t[~np.isnan(t)], 'the table of elevations')
        self = cls.__new__(cls)
        self._setup(c.shape, tau, resolution, origin, name=name, crs=None, geotransform=None,
                    operating_depth=None)
        flags = np.where(np.isnan(t), 255, above(t, self.tau)).astype(np.uint8)
        own, unsafe, first, count = copy_codes_and_mask(c, flags)
        if count:
            err = TerrainError(f'{count} cells have a code without an elevation (the first at '
                               f'flat index {first}: code {int(c.flat[first])})')
            err.first, err.count = first, count   # type: ignore[attr-defined]
            raise err
        own.setflags(write=False)
        unsafe.setflags(write=False)
        t.setflags(write=False)
        self._elevation, self._codes, self._table = None, own, t
        self.__dict__['unsafe'] = unsafe      # the cached property, computed with the copy
        return self

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_occupancy(cls, blocked: np.ndarray, *, resolution: float = 1.0,
                       origin: Sequence[float] = (0.0, 0.0), name: str = '') -> 'Terrain':
        """A binary map: 1.0 where ``blocked``, 0.0 elsewhere, ``tau = 0.5``."""
        b = np.asarray(blocked)
        if b.ndim != 2:
            raise TerrainError(f'occupancy must be a 2-D array, got shape {b.shape}')
        return cls(b.astype(bool).astype(ELEVATION_DTYPE), tau=0.5, resolution=resolution,
                   origin=origin, name=name)

    @classmethod
    def from_bathymetry(cls, seabed_m: np.ndarray, *, operating_depth: float, margin: float = 0.0,
                        resolution: float = 1.0, origin: Sequence[float] = (0.0, 0.0),
                        name: str = '', crs: str | None = None,
                        geotransform: Sequence[float] | None = None) -> 'Terrain':
        """Metric bathymetry (metres, up positive, sea level 0) for a vehicle at a depth.

        A vehicle holding ``operating_depth`` metres below the surface must keep ``margin``
        metres above the seabed, so a cell is unsafe where the seabed rises above
        ``-(operating_depth - margin)``. Elevation is normalised linearly over the tile's range
        and ``tau`` placed at that level, so ``unsafe`` is exactly that set. The terrain
        remembers ``operating_depth`` (waypoint files give it as each waypoint's depth).
        """
        z = np.asarray(seabed_m, dtype=np.float64)
        if z.ndim != 2:
            raise TerrainError(f'bathymetry must be a 2-D array, got shape {z.shape}')
        if not np.all(np.isfinite(z)):
            raise TerrainError('bathymetry has non-finite cells (fill values not masked?)')
        if operating_depth <= 0 or margin < 0 or margin >= operating_depth:
            raise TerrainError('need operating_depth > margin >= 0 '
                               f'(got depth {operating_depth}, margin {margin})')
        level = -(float(operating_depth) - float(margin))
        lo, hi = float(z.min()), float(z.max())
        if not lo < level < hi:
            raise TerrainError(
                f'safety level {level:.1f} m lies outside the seabed range '
                f'[{lo:.1f}, {hi:.1f}] m: the tile would be all safe or all unsafe at this depth')
        elev = (z - lo) / (hi - lo)
        tau = (level - lo) / (hi - lo)
        # Cells exactly at the level are safe (the rule is "rises above"): keep them <= tau.
        return cls(elev, tau=tau, resolution=resolution, origin=origin, name=name, crs=crs,
                   geotransform=geotransform, operating_depth=operating_depth)

    # ----------------------------------------------------------------- basic fields
    @property
    def elevation(self) -> np.ndarray:
        """float32 (H, W), read-only; for a terrain made :meth:`from_codes`, computed on the
        first read (two threads reading it first may both compute it: the same values)."""
        z = self._elevation
        if z is None:
            from .map_kernels import lookup_codes
            assert self._codes is not None and self._table is not None
            z = lookup_codes(self._codes, self._table)[0]
            z.setflags(write=False)
            self._elevation = z
        return z

    @property
    def elevation_codes(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(codes, table)`` of a terrain made :meth:`from_codes` (``elevation`` is
        ``table[codes]``, bit for bit; reading a cell through them builds no grid), else
        None."""
        if self._codes is None or self._table is None:
            return None
        return self._codes, self._table

    def cell_elevation(self, row: int, col: int) -> float:
        """The elevation of one cell, without computing a lazy elevation grid."""
        if self._elevation is None and self._codes is not None and self._table is not None:
            return float(self._table[self._codes[row, col]])
        return float(self.elevation[row, col])

    @property
    def shape(self) -> tuple[int, int]:
        return self._shape

    @property
    def height(self) -> int:
        return self._shape[0]

    @property
    def width(self) -> int:
        return self._shape[1]

    @cached_property
    def unsafe(self) -> np.ndarray:
        """bool (H, W): elevation > tau."""
        m = above(self.elevation, self.tau)
        m.setflags(write=False)
        return m

    @cached_property
    def unsafe_u8(self) -> np.ndarray:
        """The unsafe mask as contiguous uint8, the form compiled kernels take: a view of the
        bool mask's bytes (0 or 1), not a copy."""
        m = self.unsafe.view(np.uint8)
        m.setflags(write=False)
        return m

    @cached_property
    def gradient(self) -> tuple[np.ndarray, np.ndarray]:
        """(dZ/dx, dZ/dy) per cell, central differences (x = column, y = row), float32."""
        gy, gx = np.gradient(self.elevation)
        gx = np.ascontiguousarray(gx)
        gy = np.ascontiguousarray(gy)
        gx.setflags(write=False)
        gy.setflags(write=False)
        return gx, gy

    @cached_property
    def clearance(self) -> np.ndarray:
        """Euclidean distance (cells) from each cell centre to the nearest unsafe cell centre.

        0 on unsafe cells; ``inf`` everywhere when nothing is unsafe. float32 (distances are
        square roots of integers below 2^26 at 8192^2: seven digits are plenty).
        """
        if not self.unsafe.any():
            d = np.full(self.shape, np.inf, dtype=np.float32)
        else:
            d = ndimage.distance_transform_edt(~self.unsafe).astype(np.float32)
        d = np.ascontiguousarray(d)
        d.setflags(write=False)
        return d

    # ----------------------------------------------------------------- lookups
    def in_bounds(self, point: Sequence[float]) -> bool:
        """True when the point's nearest cell is inside the grid."""
        r, c = self.nearest_cell(point)
        return 0 <= r < self.height and 0 <= c < self.width

    @staticmethod
    def nearest_cell(point: Sequence[float]) -> tuple[int, int]:
        """(row, col) of the cell whose centre is nearest to ``(x, y)``."""
        x, y = float(point[0]), float(point[1])
        return int(np.floor(y + 0.5)), int(np.floor(x + 0.5))

    def nearest_cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised nearest cells of (..., 2) points, clipped into the grid: (rows, cols)."""
        p = np.asarray(points, dtype=np.float64)
        rows = np.floor(p[..., 1] + 0.5).astype(np.intp)
        cols = np.floor(p[..., 0] + 0.5).astype(np.intp)
        np.clip(rows, 0, self.height - 1, out=rows)
        np.clip(cols, 0, self.width - 1, out=cols)
        return rows, cols

    def points_in_bounds(self, points: np.ndarray) -> np.ndarray:
        """bool mask of (..., 2) points whose nearest cell lies inside the grid."""
        p = np.asarray(points, dtype=np.float64)
        rows = np.floor(p[..., 1] + 0.5)
        cols = np.floor(p[..., 0] + 0.5)
        return (rows >= 0) & (rows < self.height) & (cols >= 0) & (cols < self.width)

    def is_unsafe_at(self, points: np.ndarray) -> np.ndarray:
        """bool per (..., 2) point: its nearest cell is unsafe, or it lies off the grid."""
        rows, cols = self.nearest_cells(points)
        return self.unsafe[rows, cols] | ~self.points_in_bounds(points)

    def is_safe_point(self, point: Sequence[float]) -> bool:
        """The point lies on the grid and its nearest cell is safe."""
        r, c = self.nearest_cell(point)
        return 0 <= r < self.height and 0 <= c < self.width and not self.unsafe[r, c]

    def _bilinear(self, field: np.ndarray, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        x = np.clip(p[..., 0], 0.0, self.width - 1.0)
        y = np.clip(p[..., 1], 0.0, self.height - 1.0)
        c0 = np.minimum(np.floor(x).astype(np.intp), self.width - 2)
        r0 = np.minimum(np.floor(y).astype(np.intp), self.height - 2)
        fx = x - c0
        fy = y - r0
        f00 = field[r0, c0]
        f01 = field[r0, c0 + 1]
        f10 = field[r0 + 1, c0]
        f11 = field[r0 + 1, c0 + 1]
        return (f00 * (1 - fx) * (1 - fy) + f01 * fx * (1 - fy)
                + f10 * (1 - fx) * fy + f11 * fx * fy)

    def elevation_at(self, points: np.ndarray) -> np.ndarray:
        """Bilinear elevation at (..., 2) points (clamped to the grid edge)."""
        return self._bilinear(self.elevation, points)

    def gradient_at(self, points: np.ndarray) -> np.ndarray:
        """Bilinear ∇Z at (..., 2) points: (..., 2) array of (dZ/dx, dZ/dy)."""
        gx, gy = self.gradient
        return np.stack([self._bilinear(gx, points), self._bilinear(gy, points)], axis=-1)

    # ----------------------------------------------------------------- frames
    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Grid (x, y) cell units to world metres in the map frame."""
        p = np.asarray(points, dtype=np.float64)
        return np.asarray(self.origin) + self.resolution * p

    def to_grid(self, points: np.ndarray) -> np.ndarray:
        """World metres in the map frame to grid (x, y) cell units."""
        p = np.asarray(points, dtype=np.float64)
        return (p - np.asarray(self.origin)) / self.resolution

    @property
    def georeferenced(self) -> bool:
        """True when the terrain knows its CRS (and so its place on the Earth)."""
        return self.crs is not None

    def _geo(self) -> tuple[float, ...]:
        if self.geotransform is None:
            raise TerrainError(f'terrain {self.name or "(unnamed)"} is not georeferenced: it '
                               'has no CRS (load it from NetCDF, GeoTIFF or an ETOPO .npz)')
        return self.geotransform

    def to_crs(self, points: np.ndarray) -> np.ndarray:
        """Grid (x, y) cell units to (easting, northing) in the terrain's CRS."""
        a, b, c, d, e, f = self._geo()
        p = np.asarray(points, dtype=np.float64)
        x, y = p[..., 0], p[..., 1]
        return np.stack([a * x + b * y + c, d * x + e * y + f], axis=-1)

    def from_crs(self, points: np.ndarray) -> np.ndarray:
        """(easting, northing) in the terrain's CRS to grid (x, y) cell units."""
        a, b, c, d, e, f = self._geo()
        p = np.asarray(points, dtype=np.float64)
        u, v = p[..., 0] - c, p[..., 1] - f
        det = a * e - b * d
        return np.stack([(e * u - b * v) / det, (a * v - d * u) / det], axis=-1)

    def to_geographic(self, points: np.ndarray) -> np.ndarray:
        """Grid (x, y) to WGS84 ``(longitude, latitude)`` degrees (GeoJSON's axis order)."""
        from .georef import transformer
        en = self.to_crs(points)
        lon, lat = transformer(self.crs, 'EPSG:4326').transform(en[..., 0], en[..., 1])
        return np.stack([np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64)],
                        axis=-1)

    def from_geographic(self, lonlat: np.ndarray) -> np.ndarray:
        """WGS84 ``(longitude, latitude)`` degrees to grid (x, y) cell units."""
        from .georef import transformer
        self._geo()
        q = np.asarray(lonlat, dtype=np.float64)
        e, n = transformer('EPSG:4326', self.crs).transform(q[..., 0], q[..., 1])
        return self.from_crs(np.stack([np.asarray(e, dtype=np.float64),
                                       np.asarray(n, dtype=np.float64)], axis=-1))

    def with_tau(self, tau: float) -> 'Terrain':
        """The same elevation with another unsafe threshold (no longer tied to a depth)."""
        t = Terrain(self.elevation, tau=tau, resolution=self.resolution, origin=self.origin,
                    name=self.name, crs=self.crs, geotransform=self.geotransform)
        t.currents = self.currents
        return t

    # The water velocity field the time- and energy-cost planners read (core.currents);
    # None = still water.
    currents = None

    def with_currents(self, currents) -> 'Terrain':
        """The same terrain carrying a :class:`~.currents.CurrentField` of its shape (or None)."""
        if currents is not None:
            currents.check_terrain(self)
        t = copy.copy(self)
        t.currents = currents
        return t

    def __repr__(self) -> str:
        name = f' {self.name!r}' if self.name else ''
        return (f'Terrain{name}({self.height}x{self.width}, tau={self.tau:.3f}, '
                f'resolution={self.resolution:g}, unsafe={self.unsafe.mean():.1%}'
                + (f', crs={self.crs!r})' if self.crs else ')'))
