"""One rule for turning results into JSON: what JSON can say stays, the rest is said plainly.

JSON has no NaN or infinity, so every non-finite float becomes ``null`` (a reader that wants a
float reads it back as NaN); numpy scalars become Python numbers, tuples lists, small arrays
lists and larger ones a ``'array[shape]'`` summary; anything else its ``str``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['json_safe', 'ARRAY_LIMIT']

# Arrays up to this many elements are written out in full (poses, points); larger ones (paths,
# grids) are summarised by their shape.
ARRAY_LIMIT = 16


def json_safe(value: Any) -> Any:
    """``value`` in a form ``json.dumps`` writes as standard JSON (see the module docstring)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist()) if value.size <= ARRAY_LIMIT else (
            f'array{list(value.shape)}')
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)
