"""Procedural seabed: the default terrain of the benchmark and of training.

The field is a sum of the shapes a real seafloor is made of, all vectorised numpy/scipy:

- a rough abyssal plain: spectral fractional Brownian motion (power spectrum ``1/f^beta``,
  synthesised by filtering white noise in the Fourier domain; Voss, "Fractals in nature",
  The Science of Fractal Images, 1988), plus a small high-frequency roughness term;
- spreading ridges: long straight-ish ridge axes with a Gaussian cross profile whose height
  varies along strike, with ridged-noise detail (``1 - |n|``, Musgrave, Texturing and Modeling,
  ch. 16) on their flanks;
- seamounts: isolated conical/Gaussian edifices of random radius and height;
- canyons: meandering channels (smoothed random walks) cut into the relief.

The sum is mapped monotonically to ``[0, 1]`` with the ``1 - UNSAFE_FRACTION`` quantile placed
exactly at ``tau``, so the unsafe fraction is fixed whatever the seed (before the minimal
carving below). Determinism: one ``numpy.random.default_rng(seed)`` stream drives everything.

Scenario guarantee (for the five ``SCENARIOS``, scaled to other sizes with
``scaled_scenario``): every start and goal cell is safe and all ten endpoints lie in one safe
component, where connectivity is 8-connected moves with no corner cutting -- which on a grid is
exactly 4-connectivity, so ``map_kernels.label_free`` (the labels of ``scipy.ndimage.label``'s
default structure) decides it. Where the noise breaks that, the field is edited minimally: a
small disc around each endpoint is lowered below ``tau``, and a disconnected endpoint component
is joined to the main one by a narrow straight channel along the shortest gap between them
(found with a Euclidean distance transform of the main component). Edits only ever lower the
relief (never raise it), to ``0.9 tau`` on the disc or channel and blending back to the
original relief a few cells beyond, so they look like (and are) a cut passage. On the default
992 grid a seed typically needs 1-8 discs and 0-4 channels of 3-4 cells width; the rest of the
field is untouched.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from .geometry import arc_lengths
from .map_kernels import label_free
from .scenarios import scaled_scenario, SCENARIO_GRID, SCENARIOS
from .terrain import Terrain

__all__ = ['generate_seabed', 'parse_seabed_spec', 'scenario_endpoints', 'UNSAFE_FRACTION',
           'ENDPOINT_RADIUS', 'SEABED_SPEC']

SEABED_SPEC = 'seabed[:SEED[:SIZE]]'
"""How a terrain spec names the procedural seabed (``seabed``, ``seabed:3``, ``seabed:3:256``)."""

UNSAFE_FRACTION = 0.27
"""Fraction of cells above ``tau`` before carving (the issue asks for roughly 20-35 %)."""

ENDPOINT_RADIUS = 6.0
"""Radius (cells at 992) of the safe disc kept around every scenario endpoint."""

_CHANNEL_HALF_WIDTH = 1.5  # cells at 992; a channel 3-4 cells wide is still a real passage


def _spectral_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float,
                    f_low: float = 0.0, f_high: float = np.inf) -> np.ndarray:
    """Zero-mean unit-variance noise with power spectrum 1/f^beta, band-limited to [lo, hi]."""
    h, w = shape
    white = rng.standard_normal(shape)
    spec = np.fft.rfft2(white)
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    f = np.hypot(fx, fy) * SCENARIO_GRID  # cycles per 992 cells: size-independent shapes
    f[0, 0] = 1.0
    amp = f ** (-beta / 2.0)
    amp[(f < f_low) | (f > f_high)] = 0.0
    amp[0, 0] = 0.0
    field = np.fft.irfft2(spec * amp, s=shape)
    std = field.std()
    return field / std if std > 0 else field


def _polyline_mask(shape: tuple[int, int], pts: np.ndarray) -> np.ndarray:
    """Rasterise a dense polyline (points ~1 cell apart or closer) into a bool mask."""
    h, w = shape
    mask = np.zeros(shape, dtype=bool)
    r = np.clip(np.rint(pts[:, 1]).astype(np.intp), 0, h - 1)
    c = np.clip(np.rint(pts[:, 0]).astype(np.intp), 0, w - 1)
    mask[r, c] = True
    return mask


def _densify(pts: np.ndarray, step: float = 0.5) -> np.ndarray:
    s = arc_lengths(pts)
    t = np.arange(0.0, s[-1], step)
    return np.stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])], axis=1)


def _line_across(rng: np.random.Generator, size: float) -> np.ndarray:
    """A straight chord through the domain (extended past the edges), random position/angle."""
    cx, cy = rng.uniform(0.2, 0.8, 2) * size
    ang = rng.uniform(0.0, np.pi)
    d = np.array([np.cos(ang), np.sin(ang)])
    return np.array([[cx, cy] - 1.5 * size * d, [cx, cy] + 1.5 * size * d])


def _meander(rng: np.random.Generator, size: float) -> np.ndarray:
    """A canyon course: a smoothed random walk in heading, starting at a domain edge."""
    n = int(2.0 * size)
    edge = rng.integers(4)
    u = rng.uniform(0.1, 0.9) * size
    start = [(u, 0.0), (size, u), (u, size), (0.0, u)][edge]
    inward = [np.pi / 2, np.pi, -np.pi / 2, 0.0][edge]
    turn = ndimage.gaussian_filter1d(rng.standard_normal(n), sigma=size / 40.0)
    turn *= 0.03 / max(turn.std(), 1e-12)
    heading = inward + rng.uniform(-0.6, 0.6) + np.cumsum(turn)
    steps = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return start + np.concatenate([[[0.0, 0.0]], np.cumsum(steps, axis=0)])


def _relief(rng: np.random.Generator, size: int) -> np.ndarray:
    """The un-normalised seabed height field (arbitrary units, higher = shallower)."""
    shape = (size, size)
    s = size / SCENARIO_GRID  # cells per 992-cell unit: feature sizes scale with the grid

    # Abyssal plain with large-scale swell, and small-scale roughness.
    z = 1.0 * _spectral_noise(rng, shape, beta=3.2, f_low=1.0)
    z += 0.15 * _spectral_noise(rng, shape, beta=2.8, f_low=25.0)

    # Spreading ridges: Gaussian cross profile around a line, height varying along strike.
    along = _spectral_noise(rng, shape, beta=3.0, f_high=12.0)
    ridged = 1.0 - np.abs(_spectral_noise(rng, shape, beta=2.2, f_low=6.0, f_high=80.0))
    n_ridges = int(rng.integers(2, 4))
    ridge_mask = np.zeros(shape, dtype=bool)
    for _ in range(n_ridges):
        ridge_mask |= _polyline_mask(shape, _densify(_line_across(rng, size), step=0.5))
    dist = ndimage.distance_transform_edt(~ridge_mask)
    width = rng.uniform(35.0, 60.0) * s
    profile = np.exp(-0.5 * (dist / width) ** 2)
    z += profile * (1.3 + 0.5 * along) + 0.5 * profile * ridged

    # Seamounts: each a cone blended with a Gaussian, on a local window only.
    yy, xx = np.mgrid[0:size, 0:size]
    for _ in range(int(rng.integers(8, 15))):
        cx, cy = rng.uniform(0.0, size, 2)
        rad = rng.uniform(15.0, 55.0) * s
        height = rng.uniform(1.0, 2.2)
        r0, r1 = int(max(0, cy - 3 * rad)), int(min(size, cy + 3 * rad + 1))
        c0, c1 = int(max(0, cx - 3 * rad)), int(min(size, cx + 3 * rad + 1))
        d = np.hypot(xx[r0:r1, c0:c1] - cx, yy[r0:r1, c0:c1] - cy) / rad
        cone = np.clip(1.0 - d / 2.5, 0.0, 1.0)
        z[r0:r1, c0:c1] += height * (0.5 * np.exp(-0.5 * d ** 2) + 0.5 * cone)

    # Canyons: meandering cuts with a V-to-U profile.
    canyon_mask = np.zeros(shape, dtype=bool)
    for _ in range(int(rng.integers(2, 5))):
        canyon_mask |= _polyline_mask(shape, _densify(_meander(rng, size), step=0.5))
    cdist = ndimage.distance_transform_edt(~canyon_mask)
    z -= rng.uniform(0.8, 1.4) * np.exp(-(cdist / (rng.uniform(8.0, 14.0) * s)) ** 1.5)
    return z


def _normalise(z: np.ndarray, tau: float, unsafe_fraction: float) -> np.ndarray:
    """Monotone piecewise-linear map to [0, 1] placing the (1 - f) quantile exactly at tau."""
    lo, hi = float(z.min()), float(z.max())
    q = float(np.quantile(z, 1.0 - unsafe_fraction))
    out = np.empty_like(z)
    below = z <= q
    out[below] = tau * (z[below] - lo) / max(q - lo, 1e-12)
    out[~below] = tau + (1.0 - tau) * (z[~below] - q) / max(hi - q, 1e-12)
    return np.clip(out, 0.0, 1.0)


def scenario_endpoints(shape: tuple[int, int]) -> np.ndarray:
    """All ten scenario endpoints scaled to ``shape``: (10, 2) array of [x, y]."""
    pts = []
    for sc in SCENARIOS.values():
        s = sc if shape == (SCENARIO_GRID, SCENARIO_GRID) else scaled_scenario(sc, shape)
        pts.extend([s.start, s.goal])
    return np.asarray(pts, dtype=np.float64)


def _ensure_connected(z: np.ndarray, tau: float, endpoints: np.ndarray, scale: float) -> dict:
    """Carve the minimal edits that make every endpoint safe and mutually connected."""
    h, w = z.shape
    yy, xx = np.mgrid[0:h, 0:w]
    safe_level = 0.9 * tau
    cells = np.rint(endpoints[:, ::-1]).astype(np.intp)  # (row, col)
    discs = 0
    rad = max(1.5, ENDPOINT_RADIUS * scale)
    for r, c in cells:
        pad = 8 * int(np.ceil(rad))
        r0, r1, c0, c1 = max(0, r - pad), r + pad + 1, max(0, c - pad), c + pad + 1
        d = np.hypot(yy[r0:r1, c0:c1] - r, xx[r0:r1, c0:c1] - c)
        win = z[r0:r1, c0:c1]
        if np.any(win[d <= rad] > tau):
            discs += 1
        # Disc at safe_level inside rad, blending back to the original relief outside it.
        cap = safe_level + np.clip(d - rad, 0.0, None) * (1.0 - safe_level) / (4.0 * rad)
        np.minimum(win, cap, out=win)
    channels = 0
    for _ in range(2 * len(cells) + 1):
        # 4-connectivity == 8-connected, no corner cuts; ~(z <= tau) keeps a NaN cell out
        labels = label_free(~(z <= tau))
        ids = labels[cells[:, 0], cells[:, 1]]
        counts = np.bincount(ids, minlength=int(labels.max()) + 1)
        main = int(np.argmax(counts))  # the component holding most endpoints
        if np.all(ids == main):
            break
        other = int(ids[ids != main][0])
        main_mask = labels == main
        dist, (ir, ic) = ndimage.distance_transform_edt(~main_mask, return_indices=True)
        rows, cols = np.nonzero(labels == other)
        k = int(np.argmin(dist[rows, cols]))
        a = np.array([cols[k], rows[k]], dtype=np.float64)
        b = np.array([ic[rows[k], cols[k]], ir[rows[k], cols[k]]], dtype=np.float64)
        # A short straight channel along the gap, overshooting a cell at each end so the
        # carved passage overlaps both components.
        u = (b - a) / max(np.hypot(*(b - a)), 1e-9)
        pts = _densify(np.stack([a - u, b + u]), step=0.25)
        half = max(1.0, _CHANNEL_HALF_WIDTH * scale)
        mask = _polyline_mask(z.shape, pts)
        pad = 6 * half
        r0 = int(max(0, pts[:, 1].min() - pad))
        r1 = int(min(h, pts[:, 1].max() + pad + 1))
        c0 = int(max(0, pts[:, 0].min() - pad))
        c1 = int(min(w, pts[:, 0].max() + pad + 1))
        d = ndimage.distance_transform_edt(~mask[r0:r1, c0:c1])
        cap = safe_level + np.clip(d - half, 0.0, None) * (1.0 - safe_level) / (3.0 * half)
        win = z[r0:r1, c0:c1]
        np.minimum(win, cap, out=win)
        channels += 1
    else:
        raise RuntimeError('seabed carving did not connect the scenario endpoints')
    return {'endpoint_discs_lowered': discs, 'channels_carved': channels}


def parse_seabed_spec(spec: str) -> tuple[int | None, int | None] | None:
    """(seed, size) of a ``seabed[:SEED[:SIZE]]`` spec, each None where the spec leaves it out;
    None when the spec does not name the seabed. A seed or size that is not an integer is a
    ValueError naming the form."""
    key, _, arg = spec.partition(':')
    if key != 'seabed':
        return None
    seed_text, _, size_text = arg.partition(':')
    try:
        return (int(seed_text) if seed_text else None, int(size_text) if size_text else None)
    except ValueError:
        raise ValueError(f'seabed seed and size must be integers ({SEABED_SPEC}), '
                         f'got {spec!r}') from None


# Largest generated seabed: 8192^2 float64 grids are 0.5 GB each, a few of them fit a laptop.
MAX_SEABED_SIZE = 8192


def generate_seabed(size: int = SCENARIO_GRID, seed: int = 0, *, tau: float = 0.6,
                    unsafe_fraction: float = UNSAFE_FRACTION) -> Terrain:
    """A deterministic procedural seabed ``size`` x ``size``, named ``seabed-<seed>``.

    Elevation lies in [0, 1]; about ``unsafe_fraction`` of it is above ``tau``; the scenario
    endpoints (scaled to ``size``) are safe and connected (see the module docstring).
    """
    size = int(size)
    if size < 32:
        raise ValueError(f'seabed size must be at least 32 cells, got {size}')
    if size > MAX_SEABED_SIZE:  # the relief needs several float64 grids of size x size
        raise ValueError(f'seabed size must be at most {MAX_SEABED_SIZE} cells, got {size}')
    if not 0.0 < tau < 1.0:
        raise ValueError(f'tau must lie in (0, 1), got {tau}')
    if not 0.0 < unsafe_fraction < 0.6:
        raise ValueError(f'unsafe_fraction must lie in (0, 0.6), got {unsafe_fraction}')
    rng = np.random.default_rng(int(seed))
    z = _normalise(_relief(rng, size), tau, unsafe_fraction)
    _ensure_connected(z, tau, scenario_endpoints(z.shape), size / SCENARIO_GRID)
    return Terrain(z, tau=tau, name=f'seabed-{int(seed)}')
