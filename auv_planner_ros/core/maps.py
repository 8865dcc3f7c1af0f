"""Reading and writing terrains: one ``load_terrain(path)`` for every format the package knows.

Formats, chosen by extension (or a built-in name):

- ``.npy``: a 2-D elevation array in [0, 1] (options ``tau``, ``resolution``, ``origin``).
- ``.npz``: either ``elevation`` (+ optional ``tau``, ``resolution``, ``origin``), or the ETOPO
  bathymetry layout (``z`` int16, ``scale_factor``, ``lat``/``lon``, ``fill_value``).
- ``.nc`` (CF NetCDF: GEBCO, ETOPO, GMT grids, GDAL exports) and ``.tif``/``.tiff`` (GeoTIFF):
  bathymetry. Bathymetry of any of these formats is read by ``core.bathymetry``: reprojected to
  a local metric projection on square cells (``resolution``, ``projection``) and made a
  georeferenced Terrain at an operating depth and clearance (``operating_depth``, ``margin``).
- ``.yaml``: a Nav2 ``map_server`` map (YAML + PGM/PNG), decoded with the exact semantics of
  ``nav2_map_server/src/map_io.cpp`` ``loadMapFromFile`` (navigation2, Apache-2.0): the shade is
  the mean of R, G, B (plus alpha in trinary mode when the image has one) over the maximum
  value; ``occ = shade`` if ``negate`` else ``1 - shade``; trinary: ``occ > occupied_thresh`` ->
  100, ``occ < free_thresh`` -> 0, else -1; scale: the same ends, in between
  ``rint((occ - free) / (occupied - free) * 100)``, non-opaque pixels -1; raw: the pixel value
  itself when it is 0..100, else -1. Image row 0 is the top of the map, so rows are flipped:
  OccupancyGrid (and Terrain) row 0 is the bottom image row. Bare ``.pgm``/``.png`` images load
  with map_server's usual defaults (trinary, thresholds 0.65/0.196, resolution 1).
- ``.map``: a MovingAI grid benchmark map (Sturtevant, "Benchmarks for Grid-Based
  Pathfinding", IEEE TCIAIG 2012); ``.`` and ``G`` are passable, everything else blocked; the
  first map line is row 0 (``y = 0``), so scenario coordinates (x = column, y = row) apply
  unchanged. :func:`read_scen` reads the matching ``.scen`` files.
- Built-in names: ``seabed`` / ``seabed:SEED`` / ``seabed:SEED:SIZE`` (the procedural
  generator; ``size`` may also be an option) and
  ``etopo`` (the shipped ETOPO2 tile of the Mid-Atlantic Ridge, ``data/etopo_depth_pixel.nc``,
  reprojected, at its stored operating depth).

Sizes: every loader reads the size a file declares (``.npy``/``.npz`` headers, image and
MovingAI dimensions, NetCDF/GeoTIFF dimensions, the reprojected grid) and refuses more than
``max_cells`` cells (default :data:`MAX_CELLS`) before allocating anything that size. Complex
arrays are refused (their imaginary part would be lost), as are MovingAI maps of any ``type``
but ``octile``.

Occupancy values to elevation: a value v in 0..100 is elevation ``v / 100``; unknown (-1) cells
are treated as unsafe (elevation 1.0) because an AUV must not plan through unsurveyed seabed;
pass ``unknown='free'`` to read them as 0.0 instead. The default ``tau`` of occupancy maps is
0.5, so a trinary map's occupied cells (100) are exactly its unsafe cells.

Writing: :func:`save_map_server` writes YAML + 8-bit PGM in ``raw`` mode (pixel = occupancy
value), which ``map_server`` serves unchanged and :func:`load_terrain` reads back to the same
grid; :func:`terrain_occupancy` gives those 0..100 values. Both keep the unsafe mask exact at
the terrain's ``tau`` (see :func:`terrain_occupancy`); the YAML carries ``tau`` as an extra key
that map_server ignores.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any, Sequence
import zipfile

import numpy as np
import yaml

from .bathymetry import GEOTIFF_SUFFIXES, load_bathymetry, NETCDF_SUFFIXES
from .errors import MapFormatError, TerrainError
from .georef import check_cells, MAX_CELLS
from .movingai import read_movingai_map, read_scen, ScenQuery
from .terrain import as_elevation, Terrain

__all__ = ['load_terrain', 'load_bathymetry', 'read_map_server', 'MapServerMap',
           'save_map_server', 'read_image', 'read_pgm', 'write_pgm', 'decode_map_server',
           'read_movingai_map', 'read_scen', 'ScenQuery', 'terrain_occupancy',
           'occupancy_terrain', 'read_npz', 'BUILTIN_TERRAINS', 'DATA_DIR', 'ETOPO_TILE',
           'ETOPO_NPZ', 'MAX_CELLS', 'OCC_FREE', 'OCC_OCCUPIED', 'OCC_UNKNOWN']

OCC_FREE = 0
OCC_OCCUPIED = 100
OCC_UNKNOWN = -1

DATA_DIR = Path(__file__).resolve().parents[1] / 'data'
# The NetCDF original of the built-in tile, and its older 992 x 992 resampled .npz copy.
ETOPO_TILE = DATA_DIR / 'etopo_depth_pixel.nc'
ETOPO_NPZ = DATA_DIR / 'etopo_depth_pixel_992.npz'
BUILTIN_TERRAINS = ('seabed', 'seabed:SEED', 'seabed:SEED:SIZE', 'etopo')


# ---------------------------------------------------------------------- occupancy <-> terrain
def terrain_occupancy(terrain: Terrain) -> np.ndarray:
    """int8 (H, W) occupancy values 0..100 (row 0 first, OccupancyGrid order) of a terrain.

    ``round(elevation * 100)``, nudged by one step where rounding would move a cell across
    ``tau``: read back as ``value / 100`` with the same ``tau``, the unsafe mask is unchanged.
    """
    z = terrain.elevation
    q = np.rint(z * 100.0).astype(np.int16)
    unsafe = terrain.unsafe
    # Largest value that is still safe at this tau (v / 100 <= tau).
    safe_max = int(math.floor(terrain.tau * 100.0 + 1e-9))
    while safe_max / 100.0 > terrain.tau:
        safe_max -= 1
    q[unsafe & (q <= safe_max)] = safe_max + 1
    q[~unsafe & (q > safe_max)] = safe_max
    return np.clip(q, 0, 100).astype(np.int8)


def occupancy_terrain(data: np.ndarray, *, tau: float = 0.5, resolution: float = 1.0,
                      origin: Sequence[float] = (0.0, 0.0), unknown: str = 'unsafe',
                      name: str = '') -> Terrain:
    """A terrain from (H, W) occupancy values (0..100, -1 unknown), row 0 first.

    ``unknown='unsafe'`` (default) reads -1 as elevation 1.0, ``'free'`` as 0.0.
    """
    d = np.asarray(data)
    if d.ndim != 2:
        raise MapFormatError(f'occupancy data must be 2-D (H, W), got shape {d.shape}')
    if unknown not in ('unsafe', 'free'):
        raise ValueError(f"unknown must be 'unsafe' or 'free', got {unknown!r}")
    if d.dtype != np.int8:
        bad = (d < -1) | (d > 100)
        if bad.any():
            raise MapFormatError(f'occupancy values must be -1..100; {int(bad.sum())} cells '
                                 'are not')
    d = np.ascontiguousarray(d, dtype=np.int8)
    # One float32 elevation per value, kept as the values themselves (Terrain.from_codes: one
    # byte a cell until a planner reads the elevation; compiled passes that also find bad
    # values and hold no interpreter lock); the table carries the exact unsafe mask of
    # value / 100 at this tau.
    table = np.arange(256, dtype=np.int16)
    table[128:] -= 256                  # the uint8 view of an int8 value
    levels = np.where(table < 0, 1.0 if unknown == 'unsafe' else 0.0, table / 100.0)
    lut = as_elevation(np.clip(levels, 0.0, 1.0), tau)
    lut[(table < -1) | (table > 100)] = np.nan
    try:
        return Terrain.from_codes(d.view(np.uint8), lut, tau, resolution=resolution,
                                  origin=origin, name=name)
    except TerrainError as e:
        first = getattr(e, 'first', None)
        if first is None:
            raise
        raise MapFormatError(f'occupancy values must be -1 (unknown) or 0..100, found '
                             f'{int(d.flat[first])} at index {first} ({e.count} such '
                             'cells)') from None


# ---------------------------------------------------------------------- images
def _tokens(buf: bytes, pos: int, count: int) -> tuple[list[bytes], int]:
    """``count`` whitespace-separated header tokens of a netpbm file, skipping # comments."""
    out = []
    n = len(buf)
    while len(out) < count:
        while pos < n and buf[pos:pos + 1].isspace():
            pos += 1
        if pos < n and buf[pos:pos + 1] == b'#':
            while pos < n and buf[pos:pos + 1] not in (b'\n', b'\r'):
                pos += 1
            continue
        start = pos
        while pos < n and not buf[pos:pos + 1].isspace() and buf[pos:pos + 1] != b'#':
            pos += 1
        if start == pos:
            raise MapFormatError('PGM header ends early')
        out.append(buf[start:pos])
    return out, pos


def read_pgm(path: str | os.PathLike, *,
             max_cells: int = MAX_CELLS) -> tuple[np.ndarray, int]:
    """A PGM image (binary P5 8/16-bit, or ASCII P2) as ``(pixels (H, W) uint16, maxval)``.

    Image row 0 is the top row, as in the file.
    """
    p = Path(path)
    buf = _read_bytes(p)
    magic = buf[:2]
    if magic not in (b'P5', b'P2'):
        raise MapFormatError(f'{p}: not a PGM image (magic {magic!r}, expected P5 or P2)')
    try:
        (w, h, mx), pos = _tokens(buf, 2, 3)
        width, height, maxval = int(w), int(h), int(mx)
    except (ValueError, MapFormatError) as e:
        raise MapFormatError(f'{p}: malformed PGM header: {e}') from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapFormatError(f'{p}: bad PGM size {width}x{height} or maxval {maxval}')
    check_cells(p, (height, width), max_cells, 'image')
    count = width * height
    if magic == b'P2':
        try:
            vals = np.array(buf[pos:].split(), dtype=np.int64)
        except ValueError:
            raise MapFormatError(f'{p}: non-numeric pixel in ASCII PGM') from None
        if vals.size < count:
            raise MapFormatError(f'{p}: truncated: {vals.size} of {count} pixels')
        img = vals[:count]
    else:
        pos += 1  # exactly one whitespace byte separates the header from the raster
        dtype = np.dtype('u1') if maxval < 256 else np.dtype('>u2')
        need = count * dtype.itemsize
        if len(buf) - pos < need:
            raise MapFormatError(
                f'{p}: truncated: {len(buf) - pos} of {need} raster bytes')
        img = np.frombuffer(buf, dtype=dtype, count=count, offset=pos)
    if img.max(initial=0) > maxval:
        raise MapFormatError(f'{p}: pixel values exceed maxval {maxval}')
    return img.reshape(height, width).astype(np.uint16), maxval


def write_pgm(path: str | os.PathLike, pixels: np.ndarray, comment: str = '') -> None:
    """Write an 8-bit binary PGM (P5); row 0 of ``pixels`` becomes the top image row."""
    img = np.asarray(pixels)
    if img.ndim != 2 or img.min(initial=0) < 0 or img.max(initial=0) > 255:
        raise ValueError('write_pgm takes a 2-D array of 0..255 values')
    head = b'P5\n'
    if comment:
        head += b'# ' + comment.encode('ascii', 'replace') + b'\n'
    head += f'{img.shape[1]} {img.shape[0]}\n255\n'.encode()
    with open(path, 'wb') as f:
        f.write(head)
        f.write(np.ascontiguousarray(img, dtype=np.uint8).tobytes())


def read_image(path: str | os.PathLike, *,
               max_cells: int = MAX_CELLS) -> tuple[np.ndarray, np.ndarray | None, int]:
    """Any map image as ``(gray (H, W), alpha (H, W) or None, maxval)``, row 0 on top.

    ``gray`` is the mean of the colour channels, as map_server's shade is (float64, in
    0..maxval). PGM is parsed here; other formats (PNG, BMP) go through Pillow.
    """
    p = Path(path)
    if p.suffix.lower() == '.pgm':
        img, maxval = read_pgm(p, max_cells=max_cells)
        return img.astype(np.float64), None, maxval
    if not p.is_file():
        raise MapFormatError(f'image file not found: {p}')
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError as e:  # pragma: no cover - Pillow comes with matplotlib
        raise MapFormatError(f'{p}: reading this image format needs Pillow ({e})') from None
    try:
        with Image.open(p) as im:
            check_cells(p, (im.height, im.width), max_cells, 'image')
            im.load()
            mode = im.mode
            if mode == 'P':
                im = im.convert('RGBA' if 'transparency' in im.info else 'RGB')
                mode = im.mode
            if mode in ('1', 'L', 'LA', 'RGB', 'RGBA'):
                arr = np.asarray(im.convert(mode if mode != '1' else 'L'), dtype=np.float64)
                maxval = 255
            elif mode.startswith('I;16') or mode == 'I':
                arr = np.asarray(im, dtype=np.float64)
                maxval = 65535
            else:
                arr = np.asarray(im.convert('RGBA'), dtype=np.float64)
                maxval = 255
    except (UnidentifiedImageError, Image.DecompressionBombError, OSError, SyntaxError) as e:
        raise MapFormatError(f'{p}: cannot decode image: {e}') from None
    alpha = None
    if arr.ndim == 3:
        nc = arr.shape[2]
        if nc in (2, 4):
            alpha = arr[:, :, -1]
            arr = arr[:, :, :-1]
        gray = arr.mean(axis=2)
    else:
        gray = arr
    return gray, alpha, maxval


# ---------------------------------------------------------------------- map_server
@dataclass(frozen=True)
class MapServerMap:
    """A decoded map_server map: ``data`` int8 (H, W) in OccupancyGrid order (row 0 = bottom)."""

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    mode: str
    negate: bool
    occupied_thresh: float
    free_thresh: float
    image: Path
    tau: float | None = None


def decode_map_server(gray: np.ndarray, alpha: np.ndarray | None, maxval: int, *, mode: str,
                      negate: bool, occupied_thresh: float, free_thresh: float) -> np.ndarray:
    """Image (row 0 on top) to occupancy values (row 0 at the bottom), as map_io does it."""
    if mode not in ('trinary', 'scale', 'raw'):
        raise MapFormatError(f"map mode must be 'trinary', 'scale' or 'raw', got {mode!r}")
    if mode == 'trinary' and alpha is not None:
        # map_io averages the alpha channel in with R, G, B in trinary mode.
        shade = (gray * 3.0 + alpha) / 4.0 / maxval
    else:
        shade = gray / maxval
    occ = shade if negate else 1.0 - shade
    out = np.full(gray.shape, OCC_UNKNOWN, dtype=np.int16)
    if mode == 'raw':
        v = np.round(shade * 255.0)
        ok = (v >= 0) & (v <= 100)
        out[ok] = v[ok]
    else:
        occupied = occupied_thresh < occ
        free = occ < free_thresh
        out[occupied] = OCC_OCCUPIED
        out[free & ~occupied] = OCC_FREE
        if mode == 'scale':
            mid = ~occupied & ~free
            out[mid] = np.rint((occ[mid] - free_thresh)
                               / (occupied_thresh - free_thresh) * 100.0)
            if alpha is not None:
                out[alpha != maxval] = OCC_UNKNOWN
    return np.ascontiguousarray(out[::-1].astype(np.int8))


def _yaml_number(doc: dict, key: str, path: Path, default: float | None = None) -> float:
    if key not in doc:
        if default is None:
            raise MapFormatError(f'{path}: map YAML lacks the {key!r} key')
        return default
    try:
        v = float(doc[key])
    except (TypeError, ValueError):
        raise MapFormatError(f'{path}: {key!r} must be a number, got {doc[key]!r}') from None
    if not math.isfinite(v):
        raise MapFormatError(f'{path}: {key!r} must be finite')
    return v


def read_map_server(yaml_path: str | os.PathLike, *,
                    max_cells: int = MAX_CELLS) -> MapServerMap:
    """Decode a map_server YAML + image exactly as Nav2's map_server would serve it.

    Required keys: ``image``, ``resolution``, ``origin`` ([x, y, yaw]). ``negate`` (0),
    ``occupied_thresh`` (0.65), ``free_thresh`` (0.196) and ``mode`` (trinary) default to the
    map_server conventions when absent.
    """
    p = Path(yaml_path)
    text = _read_bytes(p).decode('utf-8', 'replace')
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise MapFormatError(f'{p}: malformed YAML: {e}') from None
    if not isinstance(doc, dict):
        raise MapFormatError(f'{p}: a map YAML must be a mapping of keys')
    image = doc.get('image')
    if not isinstance(image, str) or not image:
        raise MapFormatError(f'{p}: map YAML lacks a non-empty "image" key')
    image_path = Path(image) if os.path.isabs(image) else p.parent / image
    resolution = _yaml_number(doc, 'resolution', p)
    if resolution <= 0:
        raise MapFormatError(f'{p}: resolution must be positive, got {resolution}')
    origin = doc.get('origin')
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise MapFormatError(f'{p}: origin must be a list [x, y, yaw], got {origin!r}')
    try:
        ox, oy, yaw = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise MapFormatError(f'{p}: origin must hold numbers, got {origin!r}') from None
    occ_t = _yaml_number(doc, 'occupied_thresh', p, 0.65)
    free_t = _yaml_number(doc, 'free_thresh', p, 0.196)
    mode = str(doc.get('mode', 'trinary')).lower()
    negate = doc.get('negate', 0)
    if not isinstance(negate, (bool, int)) or negate not in (0, 1):
        raise MapFormatError(f'{p}: negate must be 0 or 1, got {negate!r}')
    if mode != 'raw' and not 0.0 <= free_t < occ_t <= 1.0:
        raise MapFormatError(f'{p}: need 0 <= free_thresh < occupied_thresh <= 1, '
                             f'got {free_t} and {occ_t}')
    tau = _yaml_number(doc, 'tau', p, -1.0)
    gray, alpha, maxval = read_image(image_path, max_cells=max_cells)
    data = decode_map_server(gray, alpha, maxval, mode=mode, negate=bool(negate),
                             occupied_thresh=occ_t, free_thresh=free_t)
    return MapServerMap(data=data, resolution=resolution, origin=(ox, oy, yaw), mode=mode,
                        negate=bool(negate), occupied_thresh=occ_t, free_thresh=free_t,
                        image=image_path, tau=tau if 0.0 < tau < 1.0 else None)


def save_map_server(terrain: Terrain, yaml_path: str | os.PathLike) -> Path:
    """Write the terrain as map_server YAML + 8-bit PGM (``mode: raw``); returns the PGM path.

    Pixel values are :func:`terrain_occupancy` values (0..100), image row 0 = the top = the
    terrain's last row. ``load_terrain`` reads it back to the same occupancy grid, tau,
    resolution and origin.
    """
    yp = Path(yaml_path)
    if yp.suffix.lower() not in ('.yaml', '.yml'):
        raise ValueError(f'map_server metadata must be a .yaml file, got {yp}')
    pgm = yp.with_suffix('.pgm')
    occ = terrain_occupancy(terrain)
    write_pgm(pgm, occ[::-1].astype(np.uint8),
              comment=f'auv_planner_ros {terrain.name or "terrain"} (raw occupancy 0..100)')
    doc = {
        'image': pgm.name,
        'mode': 'raw',
        'resolution': float(terrain.resolution),
        'origin': [float(terrain.origin[0]), float(terrain.origin[1]), 0.0],
        'negate': 0,
        'occupied_thresh': 0.65,
        'free_thresh': 0.196,
        'tau': float(terrain.tau),
    }
    with open(yp, 'w', encoding='utf-8') as f:
        yaml.safe_dump(doc, f, sort_keys=False, default_flow_style=None)
    return pgm


def _load_map_server(path: Path, *, tau: float | None = None, unknown: str = 'unsafe',
                     max_cells: int = MAX_CELLS, **_: Any) -> Terrain:
    m = read_map_server(path, max_cells=max_cells)
    t = tau if tau is not None else (m.tau if m.tau is not None else 0.5)
    return occupancy_terrain(m.data, tau=t, resolution=m.resolution, origin=m.origin[:2],
                             unknown=unknown, name=path.stem)


def _load_image(path: Path, *, tau: float = 0.5, unknown: str = 'unsafe', mode: str = 'trinary',
                negate: bool = False, occupied_thresh: float = 0.65, free_thresh: float = 0.196,
                resolution: float = 1.0, origin: Sequence[float] = (0.0, 0.0),
                max_cells: int = MAX_CELLS, **_: Any) -> Terrain:
    gray, alpha, maxval = read_image(path, max_cells=max_cells)
    data = decode_map_server(gray, alpha, maxval, mode=mode, negate=negate,
                             occupied_thresh=occupied_thresh, free_thresh=free_thresh)
    return occupancy_terrain(data, tau=tau, resolution=resolution, origin=origin,
                             unknown=unknown, name=path.stem)


# ---------------------------------------------------------------------- MovingAI
def _load_movingai(path: Path, *, max_cells: int = MAX_CELLS, **_: Any) -> Terrain:
    return Terrain.from_occupancy(read_movingai_map(path, max_cells=max_cells), name=path.stem)


# ---------------------------------------------------------------------- npy / npz
_REAL_KINDS = frozenset('biuf')


def _check_npy_header(f: Any, where: str, max_cells: int) -> None:
    """Read a .npy header from ``f`` and refuse it before its array is allocated."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, _, dtype = fmt.read_array_header_2_0(f)
        else:
            raise ValueError(f'unknown .npy format version {version}')
    except (ValueError, EOFError, OSError) as e:
        raise MapFormatError(f'{where}: not a readable .npy array: {e}') from None
    if dtype.kind not in _REAL_KINDS:
        raise MapFormatError(f'{where}: array dtype {dtype} is not a real number type '
                             '(complex and object arrays are refused)')
    check_cells(where, shape, max_cells, 'array')


def read_npz(p: Path, *, max_cells: int = MAX_CELLS) -> dict[str, np.ndarray]:
    """The arrays of a ``.npz``, each member's header checked against ``max_cells`` first."""
    if not p.is_file():
        raise MapFormatError(f'map file not found: {p}')
    try:
        with zipfile.ZipFile(p) as zf:
            for info in zf.infolist():
                if info.filename.endswith('.npy'):
                    with zf.open(info) as f:
                        _check_npy_header(f, f'{p}:{info.filename}', max_cells)
        with np.load(p, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        if isinstance(e, MapFormatError):
            raise
        raise MapFormatError(f'{p}: not a readable .npz archive: {e}') from None


def _load_npy(p: Path, *, tau: float = 0.6, resolution: float = 1.0,
              origin: Sequence[float] = (0.0, 0.0), max_cells: int = MAX_CELLS,
              **_: Any) -> Terrain:
    if not p.is_file():
        raise MapFormatError(f'map file not found: {p}')
    try:
        with open(p, 'rb') as f:
            _check_npy_header(f, str(p), max_cells)
        z = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        if isinstance(e, MapFormatError):
            raise
        raise MapFormatError(f'{p}: not a readable .npy array: {e}') from None
    return Terrain(z, tau=tau, resolution=resolution, origin=origin, name=p.stem)


def _load_npz_any(p: Path, **options: Any) -> Terrain:
    d = read_npz(p, max_cells=options.get('max_cells', MAX_CELLS))
    if 'elevation' in d:
        def opt(key: str, default: Any) -> Any:
            if options.get(key) is not None:
                return options[key]
            return d[key].tolist() if key in d else default
        return Terrain(d['elevation'], tau=float(opt('tau', 0.6)),
                       resolution=float(opt('resolution', 1.0)),
                       origin=tuple(opt('origin', (0.0, 0.0))), name=p.stem)
    if 'z' in d:
        return load_bathymetry(p, **options)
    raise MapFormatError(f'{p}: npz needs an "elevation" array or the bathymetry "z" layout; '
                         f'found keys {sorted(d)}')


# ---------------------------------------------------------------------- dispatch
def _read_bytes(p: Path) -> bytes:
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise MapFormatError(f'map file not found: {p}') from None
    except IsADirectoryError:
        raise MapFormatError(f'expected a map file, got a directory: {p}') from None


def _builtin(name: str, options: dict[str, Any]) -> Terrain | None:
    key, _, arg = name.partition(':')
    if key == 'seabed':
        from .seabed import generate_seabed, parse_seabed_spec
        seed, size = parse_seabed_spec(name)  # type: ignore[misc]
        seed = int(options.pop('seed', 0)) if seed is None else seed
        if size is not None:
            options['size'] = size
        kwargs = {k: options[k] for k in ('size', 'tau') if options.get(k) is not None}
        return generate_seabed(seed=seed, **kwargs)
    if key == 'etopo' and not arg:
        if not ETOPO_TILE.is_file():
            raise MapFormatError(f'the built-in ETOPO tile is missing: {ETOPO_TILE}')
        t = load_bathymetry(ETOPO_TILE, **options)
        return Terrain(t.elevation, tau=t.tau, resolution=t.resolution, origin=t.origin,
                       name='etopo', crs=t.crs, geotransform=t.geotransform,
                       operating_depth=t.operating_depth)
    return None


_LOADERS = {
    '.npy': _load_npy,
    '.npz': _load_npz_any,
    '.yaml': _load_map_server,
    '.yml': _load_map_server,
    '.map': _load_movingai,
    '.pgm': _load_image,
    '.png': _load_image,
    '.bmp': _load_image,
    **{suffix: load_bathymetry for suffix in NETCDF_SUFFIXES + GEOTIFF_SUFFIXES},
}


def load_terrain(path: str | os.PathLike, **options: Any) -> Terrain:
    """Load a terrain from a file (format by extension) or a built-in name.

    Options by format: ``tau``/``resolution``/``origin`` (npy, npz), ``operating_depth``/
    ``margin``/``units``/``resolution``/``projection``/``origin``/``variable`` (bathymetry:
    nc, tif, ETOPO npz, ``etopo``), ``tau``/``unknown`` (map_server yaml and images),
    ``seed``/``size``/``tau`` (``seabed``), ``max_cells`` (every file). Options a format does
    not use are ignored.
    """
    name = os.fspath(path)
    if not Path(name).suffix or name.startswith(('seabed:', 'etopo')):
        t = _builtin(name, dict(options))
        if t is not None:
            return t
    p = Path(name)
    loader = _LOADERS.get(p.suffix.lower())
    if loader is None:
        known = ', '.join(sorted(_LOADERS))
        raise MapFormatError(f'cannot load {name!r}: unknown extension (known: {known}; '
                             f'built-in names: {", ".join(BUILTIN_TERRAINS)})')
    return loader(p, **options)
