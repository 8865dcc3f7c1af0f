"""Shared test configuration.

Paths: ``SHARED`` is the project's sibling ``shared/`` folder (real third-party data); tests that
read it skip when it is absent, as on a user's machine.

ROS domains: every test that talks DDS takes its ``ROS_DOMAIN_ID`` from ``ros_domains`` (a
session-wide allocator; ``ros_domain`` is one id for one test), so no two tests of a run share a
domain and no file hard-codes one. Ids 0..101 are valid on every DDS vendor and port range.
"""
from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Iterator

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


class DomainIds:
    """Hands out ROS domain ids 1..101, each once per test session (then it starts over)."""

    FIRST, LAST = 1, 101

    def __init__(self) -> None:
        self._ids: Iterator[int] = itertools.cycle(range(self.FIRST, self.LAST + 1))

    def take(self) -> int:
        return next(self._ids)


@pytest.fixture(scope='session')
def ros_domains() -> DomainIds:
    return DomainIds()


@pytest.fixture
def ros_domain(ros_domains: DomainIds) -> int:
    return ros_domains.take()
