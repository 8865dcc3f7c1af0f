"""The package's numba caches are dropped when any of its sources changes (numba itself only
notices a change in a cached function's own file, not in a callee's)."""
from __future__ import annotations

import os

from auv_planner_ros import _numba_cache


def _fake_package(root):
    (root / 'core').mkdir(parents=True)
    (root / 'a.py').write_text('A = 1\n')
    (root / 'core' / 'b.py').write_text('B = 2\n')
    cache = root / 'core' / '__pycache__'
    cache.mkdir()
    files = [cache / 'b.kernel-10.py311.nbi', cache / 'b.kernel-10.py311.1.nbc']
    for f in files:
        f.write_bytes(b'x')
    keep = cache / 'b.cpython-311.pyc'
    keep.write_bytes(b'x')
    return files, keep


def test_caches_are_dropped_once_per_source_change(tmp_path):
    files, keep = _fake_package(tmp_path)
    assert _numba_cache.refresh(tmp_path)          # no stamp yet: built under unknown sources
    assert not any(f.exists() for f in files) and keep.exists()
    for f in files:                                # caches written under the current sources
        f.write_bytes(b'x')
    assert not _numba_cache.refresh(tmp_path)
    assert all(f.exists() for f in files)
    callee = tmp_path / 'a.py'                     # a callee in another file changes
    callee.write_text('A = 10\n')
    st = callee.stat()
    os.utime(callee, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert _numba_cache.refresh(tmp_path)
    assert not any(f.exists() for f in files) and keep.exists()
    assert not _numba_cache.refresh(tmp_path)


def test_a_stamp_that_cannot_be_written_is_not_an_error(tmp_path):
    """Import must not fail where the tree is not writable (here: the stamp's folder is a
    file); numba's own invalidation then still applies."""
    _fake_package(tmp_path)
    (tmp_path / '__pycache__').write_text('not a folder')
    assert _numba_cache.refresh(tmp_path) is False
    assert _numba_cache.refresh(tmp_path) is False
