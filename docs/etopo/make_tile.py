"""Rebuild the shipped ETOPO2 tile files from the GMT original ``depth_pixel.nc``.

    .venv/bin/python docs/etopo/make_tile.py ../shared/data/bathymetry/depth_pixel.nc

writes ``auv_planner_ros/data/etopo_depth_pixel.nc`` (columns 150-899 of the original: 25W-0E,
30S-5S, 750 x 750 cells of 2', int16 metres, values unchanged; the tile ``etopo`` loads) and
checks that the older 992 x 992 copy ``etopo_depth_pixel_992.npz`` is this cut resampled
bilinearly (scipy.ndimage.zoom, order 1) and stored in units of 5 m, value for value.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np
from scipy import ndimage
import xarray as xr

DATA = Path(__file__).resolve().parents[2] / 'auv_planner_ros' / 'data'
COLUMNS = slice(150, 900)
OPERATING_DEPTH_M = 3750.0
MARGIN_M = 100.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('original', type=Path, help='GMT cache/depth_pixel.nc')
    ap.add_argument('--out', type=Path, default=DATA / 'etopo_depth_pixel.nc')
    args = ap.parse_args(argv)
    with xr.open_dataset(args.original, mask_and_scale=False) as src:
        cut = src.isel(lon=COLUMNS).load()
    cut.attrs['history'] = (cut.attrs.get('history', '') + '\nauv_planner_ros '
                            'docs/etopo/make_tile.py: columns 150-899 (25W-0E), values unchanged')
    cut.attrs['source'] = ('NOAA/NGDC ETOPO2 (2 arc-minute global relief), cut "depth_pixel" '
                           'from GenericMappingTools/gmtserver-admin cache (commit 48f85cd4). '
                           'US Government work, public domain.')
    cut.attrs['operating_depth'] = OPERATING_DEPTH_M
    cut.attrs['margin'] = MARGIN_M
    cut['z'].attrs.pop('_FillValue', None)
    cut['z'].attrs.pop('actual_range', None)  # the cut's range differs from the original's
    cut['z'].attrs['units'] = 'm'
    enc = {'z': {'zlib': True, 'complevel': 9, 'shuffle': True, '_FillValue': np.int16(-32768),
                 'dtype': 'int16'}}
    cut.to_netcdf(args.out, engine='netcdf4', encoding=enc)
    npz = DATA / 'etopo_depth_pixel_992.npz'
    if npz.is_file():
        d = np.load(npz)
        z = ndimage.zoom(cut['z'].values.astype(np.float64), 992 / 750, order=1)
        same = np.array_equal(np.rint(z / 5.0).astype(np.int16), d['z'])
        print(f'{npz.name} is the 992 x 992 resampling of the cut: {same}')
        if not same:
            return 1
    print(f'wrote {args.out} ({args.out.stat().st_size} bytes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
