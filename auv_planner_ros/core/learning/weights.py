"""Weights files of the ST-Transformer, and the run-time predictor the planners call.

File format (``.pt``, a ``torch.save`` archive, never unpickling code): a plain dict
``{'format': FORMAT, 'config': {ModelConfig fields}, 'state_dict': {name: tensor}}``
of primitive types and tensors only. An *ensemble* file (``ENSEMBLE_FORMAT``, written by
:func:`save_ensemble`) holds ``'members': [state_dict, ...]`` of one config in place of
``'state_dict'``; its predictor (:class:`EnsemblePredictor`) answers with the mean of its
members' predicted displacements. The shipped file is ``auv_planner_ros/data/
st_transformer.pt`` with its model card ``st_transformer.card.json`` beside it (whose
``weights_sha256`` is the sha256 of the ``.pt`` file). It is read without torch
(:mod:`.ptfile`, tensors as numpy arrays), so a node planning with it never imports torch;
torch is imported only where a torch module is made (saving, ``untrained`` weights,
:func:`load_model`).

``untrained`` weights are the module's own initialisation under ``torch.manual_seed(seed)``,
which is what the paper ran (its ST-Transformer row is an untrained model with a fallback).
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Mapping, TYPE_CHECKING

from numba import njit
import numpy as np

from .fast import _forward, CompiledSTTransformer
from .features import _encode, ModelConfig, patch_offsets, state_shapes
from .ptfile import PtFileError, read_pt, RefusedGlobal
from ..errors import WeightsError
from ..terrain import Terrain

if TYPE_CHECKING:
    from .model import STTransformer

__all__ = ['FORMAT', 'ENSEMBLE_FORMAT', 'DATA_DIR', 'SHIPPED_WEIGHTS', 'SHIPPED_CARD',
           'save_weights', 'save_ensemble', 'predict', 'load_weights', 'load_members',
           'load_model', 'untrained_model', 'sha256_file', 'Predictor', 'EnsemblePredictor',
           'make_predictor', 'predictor_for', 'HYBRID_WEIGHTS', 'HYBRID_CARD']

FORMAT = 'auv_planner_ros.st_transformer/1'
ENSEMBLE_FORMAT = 'auv_planner_ros.st_transformer_ensemble/1'
DATA_DIR = Path(__file__).resolve().parents[2] / 'data'
SHIPPED_WEIGHTS = DATA_DIR / 'st_transformer.pt'
SHIPPED_CARD = DATA_DIR / 'st_transformer.card.json'
# The hybrid's own model (training.hybrid_model): the heading its residual term steers to.
HYBRID_WEIGHTS = DATA_DIR / 'hybrid_residual.pt'
HYBRID_CARD = DATA_DIR / 'hybrid_residual.card.json'


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, 'rb') as f:
        for chunk in iter(lambda: f.read(1 << 20), b''):
            h.update(chunk)
    return h.hexdigest()


def save_weights(model: 'STTransformer', path: str | Path) -> str:
    """Write the model (config + float32 state_dict); returns the file's sha256."""
    import torch
    sd = {k: v.detach().to(torch.float32).cpu().contiguous() for k, v in
          model.state_dict().items()}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({'format': FORMAT, 'config': model.cfg.to_dict(), 'state_dict': sd}, path)
    return sha256_file(path)


def save_ensemble(members: list[str | Path], path: str | Path) -> str:
    """Write the weights files ``members`` (one config) as one ensemble file; returns its
    sha256."""
    import torch
    loaded = [load_weights(m) for m in members]
    cfg = loaded[0][0]
    if len(loaded) < 2:
        raise WeightsError('an ensemble needs at least two members')
    if any(c != cfg for c, _ in loaded[1:]):
        raise WeightsError('the members of an ensemble must share one model config')
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({'format': ENSEMBLE_FORMAT, 'config': cfg.to_dict(),
                'members': [{k: torch.from_numpy(np.array(v, dtype=np.float32))
                             for k, v in sd.items()} for _, sd in loaded]}, path)
    return sha256_file(path)


def load_members(path: str | Path) -> tuple[ModelConfig, list[dict[str, np.ndarray]]]:
    """(config, one state_dict of float32 numpy arrays per member) of a weights file or an
    ensemble file, read without torch.

    Raises :class:`..errors.WeightsError` (one line) for a file that is not a torch archive --
    empty, text, truncated -- or whose pickle names anything but tensors and primitive types
    (refused before it runs, as ``torch.load(weights_only=True)`` refuses), and for a file of
    another format, a config the model does not accept, or tensors whose names or shapes are
    not the config's model.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'ST-Transformer weights not found: {path}')
    if path.stat().st_size == 0:
        raise WeightsError(f'{path} is empty, not an ST-Transformer weights file')
    try:
        blob = read_pt(path)
    except PtFileError as e:
        why = ('it holds pickled objects other than tensors (refused, not run)'
               if isinstance(e, RefusedGlobal) else str(e))
        raise WeightsError(f'{path} is not a loadable ST-Transformer weights file: '
                           f'{why}') from None
    if not isinstance(blob, Mapping) or blob.get('format') not in (FORMAT, ENSEMBLE_FORMAT):
        raise WeightsError(f'{path} is not an ST-Transformer weights file (format {FORMAT!r})')
    try:
        cfg = ModelConfig.from_dict(blob['config'])
        want = state_shapes(cfg)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise WeightsError(f'{path}: its model config is not usable: {e}') from None
    sds = [blob.get('state_dict')] if blob['format'] == FORMAT else blob.get('members')
    if not isinstance(sds, list) or not sds:
        raise WeightsError(f'{path}: an ensemble file without members')
    for sd in sds:
        if not isinstance(sd, Mapping) or \
                not all(isinstance(v, np.ndarray) for v in sd.values()):
            raise WeightsError(f'{path}: its state_dict is not a mapping of tensors')
        got = {k: tuple(v.shape) for k, v in sd.items()}
        if got != want:
            bad = sorted(set(want) ^ set(got)) or sorted(k for k in want if want[k] != got[k])
            raise WeightsError(f'{path}: its tensors do not fit its config ({len(bad)} differ, '
                               f'e.g. {bad[0]!r})')
    return cfg, [dict(sd) for sd in sds]


def load_weights(path: str | Path) -> tuple[ModelConfig, dict[str, np.ndarray]]:
    """(config, state_dict of float32 numpy arrays) of a one-model weights file, read without
    torch (:func:`load_members`; an ensemble file is refused: it is no single model)."""
    cfg, sds = load_members(path)
    if len(sds) != 1:
        raise WeightsError(f'{path} is an ensemble of {len(sds)} models, not one model')
    return cfg, sds[0]


def untrained_model(seed: int = 0, cfg: ModelConfig | None = None) -> 'STTransformer':
    """The module at its initialisation under ``torch.manual_seed(seed)`` (deterministic)."""
    import torch

    from .model import STTransformer
    gen_state = torch.random.get_rng_state()
    try:
        torch.manual_seed(int(seed))
        return STTransformer(cfg or ModelConfig()).eval()
    finally:
        torch.random.set_rng_state(gen_state)


def load_model(path: str | Path | None = None) -> 'STTransformer':
    """A torch module from a weights file (the shipped one by default), in eval mode."""
    import torch

    from .model import STTransformer
    cfg, sd = load_weights(SHIPPED_WEIGHTS if path is None else path)
    model = STTransformer(cfg)
    model.load_state_dict({k: torch.from_numpy(v) for k, v in sd.items()})
    return model.eval()


@njit(cache=True, nogil=True)
def _features(window, start, goal, args):
    """The model's inputs (trajectory, context, terrain patch, frame rotation) for a query;
    ``args`` as in :func:`predict`, only the last ``n_window`` rows of ``window`` read."""
    (n_window, elevation, tau, offsets, pos_scale, ctx_scale, use_terrain, patch_side,
     bilinear, _, _, _) = args
    k = window.shape[0]
    return _encode(window[max(0, k - n_window):], n_window, start, goal, elevation, tau,
                   offsets, pos_scale, ctx_scale, use_terrain, patch_side, bilinear)


@njit(cache=True, nogil=True)
def predict(window, start, goal, args):
    """:meth:`Predictor.predict` compiled end to end: features, forward and decoding.

    ``args`` is :attr:`Predictor.kernel_args`; only the last ``n_window`` rows of ``window`` are
    read. Compiled callers (the ST-Transformer's step kernel) call this directly.
    """
    use_terrain, out_scale, n_heads, w = args[6], args[9], args[10], args[11]
    k = window.shape[0]
    traj, ctx, patch, rot = _features(window, start, goal, args)
    y = _forward(traj, ctx, patch, use_terrain, n_heads, w[0], w[1], w[2], w[3], w[4], w[5],
                 w[6], w[7], w[8], w[9], w[10], w[11], w[12], w[13], w[14], w[15], w[16], w[17],
                 w[18], w[19], w[20], w[21], w[22], w[23], w[24], w[25], w[26], w[27], w[28],
                 w[29], w[30], w[31], w[32])
    out = np.empty(2)
    out[0] = window[k - 1, 0] + out_scale * (rot[0, 0] * y[0] + rot[0, 1] * y[1])
    out[1] = window[k - 1, 1] + out_scale * (rot[1, 0] * y[0] + rot[1, 1] * y[1])
    return out


@njit(cache=True, nogil=True)
def predict_mean(window, start, goal, args, stacked):
    """:meth:`EnsemblePredictor.predict` compiled: the features once, then every member's
    forward; the current position plus the mean of the members' predicted displacements, in
    the same operations and order as one :func:`predict` per member would give (bit for bit).

    ``args`` is the first member's :attr:`Predictor.kernel_args` (its weights unused);
    ``stacked`` holds each of the 33 weight arrays of :func:`_forward` with the members along
    a new first axis.
    """
    use_terrain, out_scale, n_heads = args[6], args[9], args[10]
    k = window.shape[0]
    traj, ctx, patch, rot = _features(window, start, goal, args)
    w = stacked
    px = window[k - 1, 0]
    py = window[k - 1, 1]
    dx = 0.0
    dy = 0.0
    n = w[0].shape[0]
    for m in range(n):
        y = _forward(traj, ctx, patch, use_terrain, n_heads, w[0][m], w[1][m], w[2][m],
                     w[3][m], w[4][m], w[5][m], w[6][m], w[7][m], w[8][m], w[9][m], w[10][m],
                     w[11][m], w[12][m], w[13][m], w[14][m], w[15][m], w[16][m], w[17][m],
                     w[18][m], w[19][m], w[20][m], w[21][m], w[22][m], w[23][m], w[24][m],
                     w[25][m], w[26][m], w[27][m], w[28][m], w[29][m], w[30][m], w[31][m],
                     w[32][m])
        dx += (px + out_scale * (rot[0, 0] * y[0] + rot[0, 1] * y[1])) - px
        dy += (py + out_scale * (rot[1, 0] * y[0] + rot[1, 1] * y[1])) - py
    out = np.empty(2)
    out[0] = px + dx / n
    out[1] = py + dy / n
    return out


_NO_ELEVATION = np.zeros((1, 1))


class Predictor:
    """Next-waypoint queries on one terrain: features + compiled forward, bounded cost.

    ``predict(window, start, goal)`` -> the predicted next waypoint ``p_hat`` (world cells);
    ``window`` is the recent trajectory, oldest first, last = current position (only the last
    ``cfg.window`` points are read, so the cost does not grow with the trajectory). A model
    that reads terrain (``cfg.use_terrain``) must be bound to one first (:meth:`bind`).
    """

    def __init__(self, cfg: ModelConfig, state_dict: Mapping[str, Any]) -> None:
        self.cfg = cfg
        self.forward = CompiledSTTransformer(cfg, state_dict)
        self._offsets = np.ascontiguousarray(patch_offsets(cfg), dtype=np.float64)
        self._args: tuple | None = None if cfg.use_terrain else self._make_args(
            _NO_ELEVATION, 0.5)

    def _make_args(self, elevation: np.ndarray, tau: float) -> tuple:
        cfg = self.cfg
        offsets = self._offsets if cfg.use_terrain else self._offsets[:0]
        return (int(cfg.window), elevation, float(tau), offsets, float(cfg.pos_scale),
                float(cfg.ctx_scale), bool(cfg.use_terrain), int(cfg.patch),
                cfg.sampling == 'bilinear', float(cfg.out_scale), int(cfg.n_heads),
                self.forward.weights)

    def bind(self, terrain: Terrain) -> None:
        # the terrain's own (float32) grid, not a float64 copy of it: the kernel reads it as
        # ``elevation - tau`` in float64, which gives the same values either way
        self._args = self._make_args(np.ascontiguousarray(terrain.elevation), terrain.tau)

    @property
    def kernel_args(self) -> tuple:
        """Everything :func:`predict` needs besides the query (after :meth:`bind`)."""
        if self._args is None:
            raise RuntimeError('this model reads terrain: Predictor.bind(terrain) first')
        return self._args

    def predict(self, window: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        # One compiled call for features, forward and decoding: the control loop pays one
        # dispatch per step instead of several Python hops.
        return predict(np.ascontiguousarray(window, dtype=np.float64).reshape(-1, 2),
                       np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64),
                       self.kernel_args)


class EnsemblePredictor:
    """The mean of several models' predictions (:func:`save_ensemble`): ``predict`` returns
    the current position plus the mean of the members' predicted displacements, in one
    compiled call (:func:`predict_mean`: the features once, then each member's forward); the
    same numbers as each member's :meth:`Predictor.predict` averaged (``predict_each``)."""

    def __init__(self, cfg: ModelConfig, state_dicts: list[Mapping[str, Any]]) -> None:
        self.cfg = cfg
        self.members = [Predictor(cfg, sd) for sd in state_dicts]
        self._stacked = tuple(np.ascontiguousarray(np.stack(ws)) for ws in zip(
            *(m.forward.weights for m in self.members)))

    def bind(self, terrain: Terrain) -> None:
        for m in self.members:
            m.bind(terrain)

    def predict(self, window: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return predict_mean(np.ascontiguousarray(window, dtype=np.float64).reshape(-1, 2),
                            np.asarray(start, dtype=np.float64),
                            np.asarray(goal, dtype=np.float64), self.members[0].kernel_args,
                            self._stacked)

    def predict_each(self, window: np.ndarray, start: np.ndarray,
                     goal: np.ndarray) -> np.ndarray:
        """:meth:`predict` through each member's own :meth:`Predictor.predict` (the
        reference the compiled mean is tested against)."""
        p = np.asarray(window[-1], dtype=np.float64)
        d = np.zeros(2)
        for m in self.members:
            d += m.predict(window, start, goal) - p
        return p + d / len(self.members)


_CACHE: dict[Any, tuple[ModelConfig, list[dict]]] = {}


def predictor_for(config: Any, *, default: Path = SHIPPED_WEIGHTS
                  ) -> 'Predictor | EnsemblePredictor':
    """The predictor a planner config names (``weights``, ``untrained``, ``untrained_seed``);
    ``default`` is the planner's shipped file, read for ``weights=''``."""
    return make_predictor(weights=config.weights, untrained=config.untrained,
                          untrained_seed=config.untrained_seed, default=default)


def make_predictor(*, weights: str = '', untrained: bool = False, untrained_seed: int = 0,
                   default: Path = SHIPPED_WEIGHTS) -> 'Predictor | EnsemblePredictor':
    """A predictor from a weights file ('' = ``default``, the shipped one; an ensemble file
    gives an :class:`EnsemblePredictor`) or the untrained model (cached per key)."""
    if untrained:
        key: Any = ('untrained', int(untrained_seed))
    else:
        path = Path(weights).resolve() if weights else Path(default)
        if not path.is_file():
            raise FileNotFoundError(f'ST-Transformer weights not found: {path}')
        key = ('file', str(path), path.stat().st_mtime_ns)
    if key not in _CACHE:
        if untrained:
            m = untrained_model(untrained_seed)
            _CACHE[key] = (m.cfg, [{k: v.detach().clone() for k, v in m.state_dict().items()}])
        else:
            _CACHE[key] = load_members(path)
    cfg, sds = _CACHE[key]
    if len(sds) == 1:
        return Predictor(cfg, sds[0])
    return EnsemblePredictor(cfg, sds)
