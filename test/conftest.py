"""Shared test configuration.

Paths: ``SHARED`` is the project's sibling ``shared/`` folder (real third-party data); tests that
read it skip when it is absent, as on a user's machine.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(__file__).resolve().parents[2] / 'shared'

# Numba and matplotlib caches stay inside the venv-local tree, never in $HOME of CI.
os.environ.setdefault('MPLBACKEND', 'Agg')


@pytest.fixture(scope='session')
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip('../shared (third-party test data) is not present')
    return SHARED
