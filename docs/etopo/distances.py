"""Straight-line lengths on the ETOPO tile against the WGS84 geodesic (pyproj Geod).

    .venv/bin/python docs/etopo/distances.py

For E-W lines (longitude 24.5 W to 0.5 W at five latitudes), N-S lines (29.5 S to 5.5 S at
five longitudes) and the two diagonals across the shipped tile, prints the geodesic length and
the relative error of the straight line on two grids: the metric grid ``load_terrain('etopo')``
builds (the tile reprojected to square cells) and the former reading of the 992 x 992 ``.npz``
copy, which took the latitude spacing (1' = 1852 m) as the size of square cells.
"""
from __future__ import annotations

import numpy as np
from pyproj import Geod

from auv_planner_ros.core.maps import ETOPO_NPZ, load_terrain

LATS = (-29.5, -23.5, -17.5, -11.5, -5.5)
LONS = (-24.5, -18.5, -12.5, -6.5, -0.5)


def lines() -> list[tuple[str, tuple[float, float], tuple[float, float]]]:
    out = [(f'E-W at {-lat:g} S', (-24.5, lat), (-0.5, lat)) for lat in LATS]
    out += [(f'N-S at {-lon:g} W', (lon, -29.5), (lon, -5.5)) for lon in LONS]
    out += [('SW-NE diagonal', (-24.5, -29.5), (-0.5, -5.5)),
            ('NW-SE diagonal', (-24.5, -5.5), (-0.5, -29.5))]
    return out


def main() -> None:
    geod = Geod(ellps='WGS84')
    t = load_terrain('etopo')
    d = np.load(ETOPO_NPZ)
    lat, lon = d['lat'], d['lon']
    old_res = abs(lat[1] - lat[0]) * 60.0 * 1852.0

    def old_cells(p: tuple[float, float]) -> np.ndarray:
        return np.array([(p[0] - lon[0]) / (lon[1] - lon[0]), (p[1] - lat[0]) / (lat[1] - lat[0])])

    print(f'metric grid: {t.width} x {t.height} cells of {t.resolution:.1f} m, {t.crs}')
    print(f'former grid: 992 x 992 cells taken as {old_res:.1f} m squares\n')
    print('| line | geodesic (km) | metric grid error | former grid error |')
    print('| --- | ---: | ---: | ---: |')
    for label, a, b in lines():
        g = geod.inv(a[0], a[1], b[0], b[1])[2]
        p = t.from_geographic(np.array([a, b]))
        new = float(np.hypot(*(p[1] - p[0]))) * t.resolution
        old = float(np.hypot(*(old_cells(b) - old_cells(a)))) * old_res
        print(f'| {label} | {g / 1000:.1f} | {100 * (new / g - 1):+.3f} % | '
              f'{100 * (old / g - 1):+.2f} % |')


if __name__ == '__main__':
    main()
