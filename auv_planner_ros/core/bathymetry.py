"""Bathymetry files -> georeferenced metric terrains: CF NetCDF, GeoTIFF, the ETOPO ``.npz``.

Readers (each returns a :class:`~auv_planner_ros.core.georef.GeoGrid` in metres, and checks the
file's declared size against ``max_cells`` before reading its values):

- :func:`read_netcdf` (xarray + netCDF4) honours the CF conventions: the height variable is
  ``variable`` or the first 2-D one named ``z``, ``elevation``, ``Band1``, ``depth``, ``topo``,
  ``bathymetry``, ``height`` (or the only 2-D variable); its dimensions are longitude/latitude
  (``standard_name``, ``units`` ``degrees_east``/``degrees_north``, names ``lon``/``lat``/
  ``longitude``/``latitude``/``x``/``y``) or projected ``x``/``y`` with a ``grid_mapping``, in
  either order and either direction; ``scale_factor``/``add_offset``/``_FillValue``/
  ``missing_value`` are applied by xarray; ``units`` ``m`` or ``km`` (no units: km when every
  value lies within +-15, as no seabed is deeper than 11 km); ``positive: down`` (depths) is
  turned into heights.
- :func:`read_geotiff` (rasterio) takes band 1 with its CRS, affine transform, nodata, scale,
  offset and units; a GeoTIFF without a CRS is refused.
- the ETOPO ``.npz`` layout (``z`` * ``scale_factor``, ``lat``/``lon``, ``fill_value``), as the
  ``.npz`` copies of the NetCDF originals store it.

:func:`load_bathymetry` reads any of them, puts it on square metric cells
(:func:`~auv_planner_ros.core.georef.to_metric`: local projection, default resolution the finest
metric spacing of the source) and builds the Terrain at an operating depth and clearance
(``margin``) in metres: a cell is unsafe where the seabed rises above
``-(operating_depth - margin)``, or where the tile has no data (outside the source after
reprojection). Holes inside the tile (fill values) take their nearest valid neighbour's height.
The terrain's map frame is the projected CRS: ``origin`` is the CRS position of cell (0, 0).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import MapFormatError, TerrainError
from .georef import check_cells, GeoGrid, MAX_CELLS, to_metric, WGS84
from .terrain import Terrain

__all__ = ['read_netcdf', 'read_geotiff', 'read_npz_bathymetry', 'read_bathymetry',
           'load_bathymetry', 'bathymetry_terrain', 'HEIGHT_NAMES', 'NETCDF_SUFFIXES',
           'GEOTIFF_SUFFIXES']

HEIGHT_NAMES = ('z', 'elevation', 'Band1', 'depth', 'topo', 'bathymetry', 'height')
NETCDF_SUFFIXES = ('.nc', '.nc4', '.cdf', '.grd')
GEOTIFF_SUFFIXES = ('.tif', '.tiff')
_DEFAULT_UNSAFE_FRACTION = 0.27
_LAT_UNITS = frozenset({'degrees_north', 'degree_north', 'degree_n', 'degrees_n', 'degreen',
                        'degreesn'})
_LON_UNITS = frozenset({'degrees_east', 'degree_east', 'degree_e', 'degrees_e', 'degreee',
                        'degreese'})
_KM = frozenset({'km', 'kilometre', 'kilometres', 'kilometer', 'kilometers'})
_M = frozenset({'m', 'metre', 'metres', 'meter', 'meters', 'm above sea level'})


# ------------------------------------------------------------------------ NetCDF
def _axis_kind(ds: Any, dim: str) -> str | None:
    """'lat', 'lon', 'y' or 'x' for a dimension, from its coordinate's CF attributes."""
    attrs = ds[dim].attrs if dim in ds.variables else {}
    sn = str(attrs.get('standard_name', '')).lower()
    units = str(attrs.get('units', '')).lower().replace(' ', '_')
    axis = str(attrs.get('axis', '')).upper()
    name = dim.lower()
    if sn == 'latitude' or units in _LAT_UNITS or name in ('lat', 'latitude'):
        return 'lat'
    if sn == 'longitude' or units in _LON_UNITS or name in ('lon', 'long', 'longitude'):
        return 'lon'
    if sn == 'projection_y_coordinate' or axis == 'Y' or name in ('y', 'northing'):
        return 'y'
    if sn == 'projection_x_coordinate' or axis == 'X' or name in ('x', 'easting'):
        return 'x'
    return None


def _height_variable(ds: Any, p: Path, variable: str | None) -> Any:
    if variable is not None:
        if variable not in ds.data_vars:
            raise MapFormatError(f'{p}: no variable {variable!r} (variables: '
                                 f'{", ".join(map(str, ds.data_vars))})')
        return ds[variable]
    two_d = [v for v in ds.data_vars if ds[v].squeeze().ndim == 2]
    for name in HEIGHT_NAMES:
        for v in two_d:
            if str(v).lower() == name.lower():
                return ds[v]
    if len(two_d) == 1:
        return ds[two_d[0]]
    raise MapFormatError(f'{p}: no height variable found (looked for {", ".join(HEIGHT_NAMES)} '
                         f'or a single 2-D variable; 2-D variables: {two_d}); pass variable=')


def _regular(p: Path, name: str, coord: np.ndarray) -> tuple[float, float]:
    """(first value, step) of an evenly spaced coordinate, or a one-line refusal."""
    c = np.asarray(coord, dtype=np.float64)
    if c.ndim != 1 or c.size < 2 or not np.all(np.isfinite(c)):
        raise MapFormatError(f'{p}: coordinate {name!r} must be 1-D, finite, >= 2 values')
    d = np.diff(c)
    if name.lower().startswith('lon') and np.any(np.abs(d) > 180.0):
        k = int(np.argmax(np.abs(d) > 180.0))
        raise MapFormatError(f'{p}: longitude jumps from {c[k]:g} to {c[k + 1]:g}: the tile '
                             'crosses the antimeridian with wrapped longitudes; store it with '
                             'continuous longitudes (e.g. 0..360) or cut it there')
    step = (c[-1] - c[0]) / (c.size - 1)
    if step == 0 or np.max(np.abs(d - step)) > 0.01 * abs(step):
        raise MapFormatError(f'{p}: coordinate {name!r} is not evenly spaced (steps '
                             f'{d.min():g} to {d.max():g})')
    return float(c[0]), float(step)


def _grid_mapping_crs(ds: Any, var: Any, p: Path) -> str:
    from pyproj import CRS
    gm = var.attrs.get('grid_mapping') or var.encoding.get('grid_mapping')
    if not gm or gm not in ds.variables:
        raise MapFormatError(f'{p}: projected x/y coordinates without a CRS (no grid_mapping '
                             'variable): cannot place the tile on the Earth')
    attrs = dict(ds[gm].attrs)
    try:
        wkt = attrs.get('crs_wkt') or attrs.get('spatial_ref')
        crs = CRS.from_wkt(wkt) if wkt else CRS.from_cf(attrs)
    except Exception as e:  # pyproj's CRSError: the attributes do not describe a CRS
        raise MapFormatError(f'{p}: grid_mapping {gm!r} is not a readable CRS: {e}') from None
    return crs.to_string() if crs.to_epsg() else crs.to_wkt()


def _to_metres(p: Path, z: np.ndarray, units: str, declared: str) -> np.ndarray:
    """Heights in metres from the declared units, or ``units`` when given, or the +-15 rule."""
    if units == 'auto':
        u = declared.strip().lower()
        if u in _KM:
            units = 'km'
        elif u in _M:
            units = 'm'
        else:
            finite = z[np.isfinite(z)]
            units = 'km' if finite.size and float(np.abs(finite).max()) <= 15.0 else 'm'
    if units not in ('m', 'km'):
        raise ValueError(f"units must be 'm', 'km' or 'auto', got {units!r}")
    return z * 1000.0 if units == 'km' else z


def _file_meta(attrs: dict) -> dict[str, float]:
    out = {}
    for key in ('operating_depth', 'margin'):
        if key in attrs:
            try:
                out[key] = float(np.asarray(attrs[key]).item())
            except (TypeError, ValueError):
                pass
    return out


def read_netcdf(path: str | os.PathLike, *, variable: str | None = None, units: str = 'auto',
                max_cells: int = MAX_CELLS) -> GeoGrid:
    """A CF NetCDF height grid (see the module docstring for what is recognised)."""
    import xarray as xr
    p = Path(path)
    if not p.is_file():
        raise MapFormatError(f'map file not found: {p}')
    try:
        ds = xr.open_dataset(p, decode_times=False)
    except Exception as e:  # netCDF4/h5py/xarray each raise their own types
        raise MapFormatError(f'{p}: not a readable NetCDF file: {type(e).__name__}: '
                             f'{str(e).splitlines()[0] if str(e) else ""}') from None
    with ds:
        var = _height_variable(ds, p, variable).squeeze(drop=True)
        if var.ndim != 2:
            raise MapFormatError(f'{p}: variable {var.name!r} must be 2-D, has dims {var.dims}')
        check_cells(p, var.shape, max_cells, f'variable {var.name!r}')
        kinds = {dim: _axis_kind(ds, str(dim)) for dim in var.dims}
        by_kind = {k: d for d, k in kinds.items() if k}
        if {'lat', 'lon'} <= set(by_kind):
            ydim, xdim, crs = by_kind['lat'], by_kind['lon'], WGS84
        elif {'x', 'y'} <= set(by_kind):
            ydim, xdim = by_kind['y'], by_kind['x']
            crs = _grid_mapping_crs(ds, var, p)
        else:
            raise MapFormatError(f'{p}: no recognisable coordinates for {var.name!r}: its '
                                 f'dimensions {tuple(map(str, var.dims))} are neither '
                                 'longitude/latitude nor projected x/y (CF standard_name, '
                                 'units or axis attributes)')
        for dim in (xdim, ydim):
            if dim not in ds.variables:
                raise MapFormatError(f'{p}: dimension {dim!r} has no coordinate values')
        x0, dx = _regular(p, 'lon' if crs == WGS84 else str(xdim), ds[xdim].values)
        y0, dy = _regular(p, str(ydim), ds[ydim].values)
        try:
            z = np.asarray(var.transpose(ydim, xdim).values, dtype=np.float64)
        except (OSError, RuntimeError, ValueError) as e:
            raise MapFormatError(f'{p}: cannot read {var.name!r}: {e}') from None
        z = _to_metres(p, z, units, str(var.attrs.get('units', '')))
        if str(var.attrs.get('positive', 'up')).lower() == 'down':
            z = -z
        meta = _file_meta(ds.attrs)
    return GeoGrid(z, crs, (dx, 0.0, x0, 0.0, dy, y0), str(p), meta)


# ------------------------------------------------------------------------ GeoTIFF
def read_geotiff(path: str | os.PathLike, *, units: str = 'auto',
                 max_cells: int = MAX_CELLS) -> GeoGrid:
    """Band 1 of a GeoTIFF with its CRS and transform (rasterio)."""
    import rasterio
    from rasterio.errors import RasterioError
    p = Path(path)
    if not p.is_file():
        raise MapFormatError(f'map file not found: {p}')
    try:
        with rasterio.open(p) as src:
            if src.crs is None:
                raise MapFormatError(f'{p}: the GeoTIFF has no CRS: cannot place the tile on '
                                     'the Earth (write it with a crs=...)')
            check_cells(p, (src.height, src.width), max_cells, 'raster')
            band = src.read(1, masked=True)
            z = np.ma.filled(band.astype(np.float64), np.nan)
            scale = float(src.scales[0]) if src.scales else 1.0
            offset = float(src.offsets[0]) if src.offsets else 0.0
            declared = (src.units[0] if src.units else '') or ''
            t = src.transform
            crs = src.crs.to_string()
            meta = _file_meta(src.tags())
    except RasterioError as e:
        raise MapFormatError(f'{p}: not a readable GeoTIFF: {e}') from None
    z = _to_metres(p, z * scale + offset, units, declared)
    # rasterio's transform maps pixel corners; the GeoGrid one maps cell centres.
    centre = (t.a, t.b, t.c + 0.5 * (t.a + t.b), t.d, t.e, t.f + 0.5 * (t.d + t.e))
    return GeoGrid(z, crs, centre, str(p), meta)


# ------------------------------------------------------------------------ ETOPO npz
def read_npz_bathymetry(path: str | os.PathLike, d: dict[str, np.ndarray], *,
                        units: str = 'auto') -> GeoGrid | np.ndarray:
    """The ETOPO ``.npz`` layout as a GeoGrid, or bare metres when it has no ``lat``/``lon``."""
    p = Path(path)
    raw = np.asarray(d['z'])
    if raw.ndim != 2:
        raise MapFormatError(f'{p}: "z" must be 2-D, got shape {raw.shape}')
    if np.iscomplexobj(raw):
        raise MapFormatError(f'{p}: "z" must be real, got {raw.dtype}')
    z = raw.astype(np.float64) * float(np.asarray(d.get('scale_factor', 1.0)))
    if 'fill_value' in d:
        z[raw == np.asarray(d['fill_value']).item()] = np.nan
    z[~np.isfinite(z)] = np.nan
    z = _to_metres(p, z, units, '')
    lat, lon = d.get('lat'), d.get('lon')
    if lat is None or lon is None or np.size(lat) != raw.shape[0] or \
            np.size(lon) != raw.shape[1]:
        return z
    x0, dx = _regular(p, 'lon', lon)
    y0, dy = _regular(p, 'lat', lat)
    return GeoGrid(z, WGS84, (dx, 0.0, x0, 0.0, dy, y0), str(p), _file_meta(d))


def read_bathymetry(path: str | os.PathLike, *, variable: str | None = None,
                    units: str = 'auto', max_cells: int = MAX_CELLS) -> GeoGrid:
    """Any georeferenced bathymetry file (NetCDF, GeoTIFF, ETOPO ``.npz``) as a GeoGrid."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in NETCDF_SUFFIXES:
        return read_netcdf(p, variable=variable, units=units, max_cells=max_cells)
    if suffix in GEOTIFF_SUFFIXES:
        return read_geotiff(p, units=units, max_cells=max_cells)
    from .maps import read_npz
    g = read_npz_bathymetry(p, read_npz(p, max_cells=max_cells), units=units)
    if not isinstance(g, GeoGrid):
        raise MapFormatError(f'{p}: this bathymetry .npz has no lat/lon coordinates')
    return g


# ------------------------------------------------------------------------ terrain
def _default_level(seabed_m: np.ndarray, unsafe_fraction: float) -> float:
    """The height (m) above which ``unsafe_fraction`` of the tile lies, rounded to 10 m.

    Never above -100 m: on a tile that is mostly land the vehicle still needs water to run in.
    """
    q = float(np.round(np.quantile(seabed_m, 1.0 - unsafe_fraction) / 10.0) * 10.0)
    return min(q, -100.0)


def bathymetry_terrain(z: np.ndarray, *, source: str, operating_depth: float | None,
                       margin: float | None, resolution: float, origin: Sequence[float],
                       meta: dict[str, float], crs: str | None = None,
                       geotransform: Sequence[float] | None = None) -> Terrain:
    """Metric heights (NaN = no data, made unsafe) to a Terrain at the operating depth."""
    valid = np.isfinite(z)
    if not valid.any():
        raise MapFormatError(f'{source}: every bathymetry cell is a fill value (no data)')
    if margin is None:
        margin = meta.get('margin', 50.0)
    if operating_depth is None:
        operating_depth = meta.get('operating_depth')
        if operating_depth is None:
            operating_depth = -_default_level(z[valid], _DEFAULT_UNSAFE_FRACTION) + margin
    # No data reads as the highest seabed of the tile, which is unsafe at every depth that
    # leaves any cell unsafe (from_bathymetry refuses the others).
    filled = np.where(valid, z, np.max(z[valid]))
    try:
        return Terrain.from_bathymetry(filled, operating_depth=operating_depth, margin=margin,
                                       resolution=resolution, origin=origin,
                                       name=Path(source).stem, crs=crs,
                                       geotransform=geotransform)
    except TerrainError as e:
        raise TerrainError(f'{source}: {e}') from None


def load_bathymetry(path: str | os.PathLike, *, operating_depth: float | None = None,
                    margin: float | None = None, units: str = 'auto',
                    resolution: float | None = None, projection: str = 'laea',
                    origin: Sequence[float] | None = None, tau: float | None = None,
                    variable: str | None = None, max_cells: int = MAX_CELLS,
                    **_: Any) -> Terrain:
    """A bathymetry file as a metric, georeferenced Terrain (see the module docstring).

    ``operating_depth`` / ``margin`` (the clearance kept above the seabed) default to the
    values stored in the file, else a margin of 50 m and the depth at which about 27 % of the
    tile is unsafe. ``resolution`` is the cell size of the metric grid (default: the finest
    metric spacing of the source); ``projection`` the local projection of geographic tiles
    (``laea``, ``aeqd``, ``tmerc``, ``utm`` or a CRS string); ``origin`` moves the map frame
    off the CRS.
    ``tau`` is refused: on bathymetry it follows from the depth.
    """
    p = Path(path)
    if tau is not None:
        raise ValueError(f'{p}: bathymetry takes operating_depth/margin, not tau (tau follows '
                         'from the depth)')
    if p.suffix.lower() == '.npz':
        from .maps import read_npz
        d = read_npz(p, max_cells=max_cells)
        if 'z' not in d:
            raise MapFormatError(f'{p}: bathymetry npz needs a "z" array')
        grid = read_npz_bathymetry(p, d, units=units)
        if not isinstance(grid, GeoGrid):  # metric already, cells taken as square
            res = resolution or (float(np.asarray(d['resolution'])) if 'resolution' in d
                                 else 1.0)
            return bathymetry_terrain(grid, source=str(p), operating_depth=operating_depth,
                                      margin=margin, resolution=res,
                                      origin=origin or (0.0, 0.0), meta=_file_meta(d))
    else:
        grid = read_bathymetry(p, variable=variable, units=units, max_cells=max_cells)
    m = to_metric(grid, resolution=resolution, projection=projection, max_cells=max_cells)
    if not np.isfinite(m.values).any():
        raise MapFormatError(f'{p}: no data left after reprojection')
    org = m.origin if origin is None or len(origin) == 0 else tuple(origin)
    if not all(math.isfinite(v) for v in org):
        raise ValueError(f'origin must be finite, got {org}')
    return bathymetry_terrain(m.values, source=str(p), operating_depth=operating_depth,
                              margin=margin, resolution=m.resolution, origin=org,
                              meta=grid.meta, crs=m.crs, geotransform=m.geotransform)
