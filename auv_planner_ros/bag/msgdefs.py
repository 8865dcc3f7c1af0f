"""Full ``ros2msg`` message definitions and type hashes from the installed interface files.

The MCAP ``ros2`` profile stores with each schema the complete definition text: the type's own
``.msg`` file followed, for every type it depends on, by a line of 80 ``=`` and a line
``MSG: pkg/Type`` and that type's ``.msg`` text. This is what rosbag2's
``LocalMessageDefinitionSource`` writes (rosbag2_cpp, ``local_message_definition_source.cpp``)
and what Foxglove and ``rosbags`` parse. The RIHS01 type hash comes from the ``.json`` type
description rosidl installs beside each ``.msg`` (REP 2011).

The interface files live in ``<prefix>/share/<pkg>/msg/``; prefixes are taken from
``AMENT_PREFIX_PATH`` and, because the ROS wheels in a venv need no sourcing, from
``sys.prefix`` and the prefix the package's Python module is installed under.
"""
from __future__ import annotations

import functools
import importlib
import json
import os
from pathlib import Path
import re
import sys

from .errors import MessageDefinitionNotFound

__all__ = ['message_definition', 'type_hash', 'find_interface_file', 'normalize_type',
           'import_message_type', 'DELIMITER']

DELIMITER = '=' * 80

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration',
})
_FIELD = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s+[A-Za-z_]\w*')


def normalize_type(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type`` (the rosbag2 topic type form)."""
    parts = msgtype.strip('/').split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3:
        return '/'.join(parts)
    raise MessageDefinitionNotFound(f'not a ROS message type name: {msgtype!r}')


@functools.lru_cache(maxsize=None)
def _prefixes() -> tuple[Path, ...]:
    found: list[Path] = []
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if entry:
            found.append(Path(entry))
    found.append(Path(sys.prefix))
    # the ROS wheels install share/ next to lib/pythonX.Y/site-packages
    try:
        import builtin_interfaces
        found.append(Path(builtin_interfaces.__file__).resolve().parents[4])
    except (ImportError, IndexError):
        pass
    unique: list[Path] = []
    for p in found:
        if p not in unique and (p / 'share').is_dir():
            unique.append(p)
    return tuple(unique)


def find_interface_file(msgtype: str, suffix: str = '.msg') -> Path:
    """Path of the installed interface file of ``pkg/msg/Type`` (``suffix`` .msg or .json)."""
    pkg, kind, name = normalize_type(msgtype).split('/')
    for prefix in _prefixes():
        path = prefix / 'share' / pkg / kind / f'{name}{suffix}'
        if path.is_file():
            return path
    raise MessageDefinitionNotFound(
        f'no {kind}/{name}{suffix} of package {pkg!r} under '
        f'{", ".join(str(p / "share") for p in _prefixes()) or "(no prefix)"}')


def _dependencies(pkg: str, text: str) -> list[str]:
    deps: list[str] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        m = _FIELD.match(line)
        if not m or '=' in line.split()[0]:
            continue
        ftype = m.group(1)
        if ftype in _PRIMITIVES:
            continue
        if ftype == 'Header':
            ftype = 'std_msgs/Header'
        if '/' not in ftype:
            ftype = f'{pkg}/{ftype}'
        full = normalize_type(ftype)
        if full not in deps:
            deps.append(full)
    return deps


@functools.lru_cache(maxsize=256)
def message_definition(msgtype: str) -> str:
    """The full ``ros2msg`` schema text of ``msgtype`` with its dependencies appended.

    Dependencies appear once each, depth-first in order of first use, as rosbag2 does.
    Raises :class:`MessageDefinitionNotFound` when a ``.msg`` file is not installed.
    """
    root = normalize_type(msgtype)
    texts: dict[str, str] = {}

    def visit(t: str) -> None:
        if t in texts:
            return
        texts[t] = find_interface_file(t).read_text(encoding='utf-8')
        for dep in _dependencies(t.split('/')[0], texts[t]):
            visit(dep)

    visit(root)
    out = texts.pop(root)
    for name, text in texts.items():
        pkg, _, short = name.split('/')
        out += f'\n{DELIMITER}\nMSG: {pkg}/{short}\n{text}'
    return out


@functools.lru_cache(maxsize=256)
def type_hash(msgtype: str) -> str:
    """The ``RIHS01_...`` type description hash of ``msgtype``, '' when unknown."""
    full = normalize_type(msgtype)
    try:
        doc = json.loads(find_interface_file(full, '.json').read_text(encoding='utf-8'))
    except (MessageDefinitionNotFound, OSError, ValueError):
        return ''
    for entry in doc.get('type_hashes', []):
        if entry.get('type_name') == full:
            return str(entry.get('hash_string', ''))
    return ''


def import_message_type(msgtype: str) -> type:
    """The generated Python class of ``pkg/msg/Type`` (needs the interface package installed)."""
    pkg, kind, name = normalize_type(msgtype).split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
    except (ImportError, AttributeError) as e:
        raise MessageDefinitionNotFound(f'cannot import {pkg}/{kind}/{name}: {e}') from None
