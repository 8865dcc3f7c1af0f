"""Benchmark results on disk: write a results directory and read it back.

Files written into a results directory (and read back by :func:`load_results`):

- ``results.csv``: one row per planner x scenario x seed, every :class:`BenchRow` field;
- ``results.json``: the same rows plus the run's metadata, the placed scenarios, the length
  bounds, warm-up times, missing planners and the C++ yardstick timings (NaN stored as null,
  :func:`core.jsonsafe.json_safe`);
- ``paths.npz``: every run's path (key ``planner__scenario__seed``), for re-rendering figures;
- ``terrain.npz``: the elevation grid, only when the run used an in-memory terrain that no
  spec string can rebuild.

The Markdown report is :mod:`core.report`.
"""
from __future__ import annotations

import csv
from dataclasses import asdict, fields
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .bench import BenchResults, BenchRow, LengthBounds
from .jsonsafe import json_safe
from .scenarios import Scenario
from .terrain import Terrain

__all__ = ['write_results', 'load_results', 'load_terrain_of']


def _nan(v: Any) -> float:
    return math.nan if v is None else float(v)


def write_results(results: BenchResults, out_dir: Path | str, *,
                  terrain: Terrain | None = None) -> list[Path]:
    """``results.csv``, ``results.json``, ``paths.npz`` (and ``terrain.npz`` when given)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in fields(BenchRow)]
    with open(out / 'results.csv', 'w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for r in results.rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v)
                        for k, v in asdict(r).items()})
    doc = {
        'format': 'auv_planner_ros.bench/1',
        'meta': results.meta,
        'scenarios': [{'name': s.name, 'start': list(s.start), 'goal': list(s.goal)}
                      for s in results.scenarios],
        'bounds': {k: asdict(v) for k, v in results.bounds.items()},
        'warmup_s': results.warmup,
        'missing': results.missing,
        'cpp_reference': results.cpp_reference,
        'rows': [asdict(r) for r in results.rows],
    }
    (out / 'results.json').write_text(json.dumps(json_safe(doc), indent=1) + '\n')
    np.savez_compressed(out / 'paths.npz', **{k.replace('/', '__'): v
                                              for k, v in results.paths.items()})
    written = [out / 'results.csv', out / 'results.json', out / 'paths.npz']
    if terrain is not None:
        np.savez_compressed(out / 'terrain.npz', elevation=terrain.elevation,
                            tau=terrain.tau, resolution=terrain.resolution,
                            origin=np.asarray(terrain.origin))
        written.append(out / 'terrain.npz')
    return written


def load_results(out_dir: Path | str) -> BenchResults:
    """A results directory written by :func:`write_results`, back as :class:`BenchResults`."""
    out = Path(out_dir)
    js = out / 'results.json'
    if not js.is_file():
        raise FileNotFoundError(f'{out}: no results.json (run `auv-planner bench --out {out}`)')
    doc = json.loads(js.read_text())
    rows = [BenchRow.from_dict(d) for d in doc['rows']]
    scen = [Scenario(s['name'], tuple(s['start']), tuple(s['goal'])) for s in doc['scenarios']]
    refs = {k: LengthBounds(v['scenario'], _nan(v['euclid']), _nan(v['octile']),
                            _nan(v['any_angle']), v.get('note', ''),
                            _nan(v.get('exact')))
            # 'references' is the key of results written before the rename
            for k, v in doc.get('bounds', doc.get('references', {})).items()}
    paths: dict[str, np.ndarray] = {}
    pz = out / 'paths.npz'
    if pz.is_file():
        with np.load(pz) as z:
            paths = {k.replace('__', '/'): z[k] for k in z.files}
    return BenchResults(rows=rows, scenarios=scen, bounds=refs,
                        warmup={k: float(v) for k, v in doc.get('warmup_s', {}).items()},
                        missing=dict(doc.get('missing', {})), meta=doc.get('meta', {}),
                        paths=paths, cpp_reference=list(doc.get('cpp_reference', [])))


def load_terrain_of(out_dir: Path | str, results: BenchResults) -> Terrain:
    """The terrain a results directory was measured on (saved grid, else rebuilt from spec)."""
    tz = Path(out_dir) / 'terrain.npz'
    if tz.is_file():
        with np.load(tz) as z:
            return Terrain(z['elevation'], tau=float(z['tau']),
                           resolution=float(z['resolution']), origin=tuple(z['origin']))
    from .bench import build_terrain
    return build_terrain(str(results.meta.get('terrain', 'seabed')))
