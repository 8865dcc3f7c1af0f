"""What machine a measurement ran on: CPU model, cores, memory, OS, library versions.

One description for every report that states its machine (the benchmark's report, the model
card, the sweep throughput figures).
"""
from __future__ import annotations

import importlib.metadata
import math
import os
from pathlib import Path
import platform
from typing import Any

__all__ = ['cpu_model', 'machine_info', 'version', 'load_average']


def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ''


def version(dist: str) -> str:
    """The installed version of distribution ``dist``, or 'not installed'."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return 'not installed'


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo where there is one)."""
    for line in _read('/proc/cpuinfo').splitlines():
        if line.startswith('model name'):
            return line.split(':', 1)[1].strip()
    return platform.processor() or platform.machine()


def load_average() -> float:
    """The 1-minute load average (NaN where the OS has none): a timing is only as good as
    the machine was quiet, so reports state it."""
    return round(os.getloadavg()[0], 1) if hasattr(os, 'getloadavg') else math.nan


def machine_info() -> dict[str, Any]:
    """CPU model, cores, RAM, OS and the versions that shape the timings."""
    ram_gb = math.nan
    for line in _read('/proc/meminfo').splitlines():
        if line.startswith('MemTotal:'):
            ram_gb = int(line.split()[1]) / 1024 ** 2
            break
    return {
        'cpu': cpu_model(),
        'cores': os.cpu_count() or 1,
        'ram_gb': round(ram_gb, 1),
        'os': f'{platform.system()} {platform.release()}',
        'python': platform.python_version(),
        'versions': {d: version(d) for d in (
            'auv_planner_ros', 'numpy', 'scipy', 'numba', 'torch', 'matplotlib')},
    }
