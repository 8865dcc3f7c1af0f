"""MovingAI grid benchmark maps and scenarios (Sturtevant, "Benchmarks for Grid-Based
Pathfinding", IEEE TCIAIG 2012).

``.`` and ``G`` are passable, everything else blocked; the first map line is row 0 (``y = 0``),
so scenario coordinates (x = column, y = row) apply unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path

import numpy as np

from .errors import MapFormatError
from .georef import check_cells, MAX_CELLS

__all__ = ['read_movingai_map', 'read_scen', 'ScenQuery']

_MOVINGAI_PASSABLE = frozenset('.G')


def _read_bytes(p: Path) -> bytes:
    from .maps import _read_bytes as read
    return read(p)


@dataclass(frozen=True)
class ScenQuery:
    """One MovingAI scenario row: x = column, y = row; octile optimum, no corner cutting."""

    bucket: int
    map: str
    width: int
    height: int
    start: tuple[float, float]
    goal: tuple[float, float]
    optimal_length: float


def read_movingai_map(path: str | os.PathLike, *, max_cells: int = MAX_CELLS) -> np.ndarray:
    """bool (H, W) blocked mask of a MovingAI ``.map``; first map line is row 0.

    Only ``type octile`` maps (the grid benchmark's, and the default when the header has no
    ``type``) are read: the package's grids are square-celled, not hex or tiled.
    """
    p = Path(path)
    lines = _read_bytes(p).decode('ascii', 'replace').splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if not line:
            continue
        if line.lower() == 'map':
            break
        key, _, value = line.partition(' ')
        header[key.lower()] = value.strip()
    else:
        raise MapFormatError(f'{p}: MovingAI header has no "map" line')
    try:
        h, w = int(header['height']), int(header['width'])
    except (KeyError, ValueError):
        raise MapFormatError(f'{p}: MovingAI header needs integer height and width, '
                             f'got {header}') from None
    if h <= 0 or w <= 0:
        raise MapFormatError(f'{p}: bad MovingAI size {w}x{h}')
    kind = header.get('type', 'octile').lower()
    if kind != 'octile':
        raise MapFormatError(f'{p}: MovingAI map type {kind!r} is not supported (only octile)')
    check_cells(p, (h, w), max_cells, 'MovingAI map')
    rows = [ln.rstrip('\r\n') for ln in lines[i:i + h]]
    if len(rows) < h:
        raise MapFormatError(f'{p}: truncated: {len(rows)} of {h} map rows')
    short = [k for k, r in enumerate(rows) if len(r) < w]
    if short:
        raise MapFormatError(f'{p}: map row {short[0]} has {len(rows[short[0]])} of {w} cells')
    grid = np.frombuffer(''.join(r[:w] for r in rows).encode('ascii', 'replace'),
                         dtype=np.uint8).reshape(h, w)
    passable = np.zeros(256, dtype=bool)
    for ch in _MOVINGAI_PASSABLE:
        passable[ord(ch)] = True
    return ~passable[grid]


def read_scen(path: str | os.PathLike) -> list[ScenQuery]:
    """Rows of a MovingAI ``.scen`` (``version 1`` / ``1.0``, tab- or space-separated, CRLF)."""
    p = Path(path)
    out = []
    for k, line in enumerate(_read_bytes(p).decode('utf-8', 'replace').splitlines()):
        parts = line.split()
        if not parts or parts[0].lower() == 'version':
            continue
        if len(parts) != 9:
            raise MapFormatError(f'{p}:{k + 1}: a scen row has 9 fields, got {len(parts)}')
        try:
            b, mp, w, h, sx, sy, gx, gy, opt = parts
            out.append(ScenQuery(int(b), mp, int(w), int(h), (float(sx), float(sy)),
                                 (float(gx), float(gy)), float(opt)))
        except ValueError:
            raise MapFormatError(f'{p}:{k + 1}: malformed scen row {line!r}') from None
    return out
