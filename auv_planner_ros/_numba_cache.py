"""Keeps numba's on-disk caches of this package consistent with its sources.

numba invalidates a cached function when *its own* source file changes, not when a function
it calls from another file does ("changes in symbols defined in another file are not
detected", numba's caching notes). After an update of a source checkout (``git pull`` on the
editable install) a cached kernel could therefore keep running an old callee. At import, a
stamp of every source file of the package (path, size, mtime) is compared with the one the
caches were built under; when it differs, the package's numba cache files
(``__pycache__/*.nbi``, ``*.nbc``) are removed and the stamp is rewritten, so everything
compiles afresh once. Any failure (a read-only install) is ignored: numba's own per-file
invalidation still applies.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ['sources_stamp', 'refresh']

ROOT = Path(__file__).resolve().parent
STAMP_NAME = 'numba-sources.stamp'


def sources_stamp(root: Path = ROOT) -> str:
    """sha256 over (relative path, size, mtime) of every ``.py`` file below ``root``."""
    h = hashlib.sha256()
    for p in sorted(root.rglob('*.py')):
        st = p.stat()
        h.update(f'{p.relative_to(root).as_posix()}:{st.st_size}:{st.st_mtime_ns}\n'.encode())
    return h.hexdigest()


def refresh(root: Path = ROOT) -> bool:
    """Remove the numba caches below ``root`` if its sources changed since they were built;
    True when it did."""
    stamp_file = root / '__pycache__' / STAMP_NAME
    try:
        stamp = sources_stamp(root)
        if stamp_file.is_file() and stamp_file.read_text() == stamp:
            return False
        for pattern in ('*.nbi', '*.nbc'):
            for f in root.rglob(f'__pycache__/{pattern}'):
                f.unlink(missing_ok=True)
        stamp_file.parent.mkdir(exist_ok=True)
        tmp = stamp_file.with_name(f'{STAMP_NAME}.{os.getpid()}.tmp')
        tmp.write_text(stamp)
        os.replace(tmp, stamp_file)
        return True
    except OSError:
        return False
