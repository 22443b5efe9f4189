"""numba's on-disk cache kept honest for compiled code that inlines compiled code of other files.

numba stamps a cached function (``@njit(cache=True)``) with the content hash of the ONE file that
defines it and reuses the cached machine code while that hash is unchanged.  But a compiled function
carries the compiled code of every compiled function it calls: the batch loop of the simulator, for
example, inlines the control law's ``control_step`` (``controller/_kernels.py``).  Editing the law
(say ``sat``) changes ``controller/_kernels.py`` only, so the batch loop's cache entry still looks
fresh and the old law keeps running.

The rule: a module whose compiled functions call compiled functions of other files declares those
files with :func:`stamp_covers` *before* its first ``@njit(cache=True)``::

    from common.jitcache import stamp_covers
    from controller import kernel_abi

    law = kernel_abi.compiled_law()
    stamp_covers(__file__, law.__file__)

Every cached function of that module is then stamped with the hashes of its own file and of every
declared file (and, transitively, of the files those declared); an edit of any of them recompiles
it.  Modules that call only functions of their own file need nothing (numba's stamp is honest for
them).  ``tests/test_jit_cache.py`` edits an inlined function (``sat``) in a copy of the packages and checks that
the caller's result changes, and that an unchanged tree is served from the cache.

Mechanism: :class:`CoveringLocator`, put first in numba's list of cache locators
(``numba.core.caching.CacheImpl._locator_classes``) when this module is imported.  For a declared
file it wraps the locator numba would have chosen (same cache directory, ``NUMBA_CACHE_DIR``
honoured, same file names) and replaces only the source stamp; for every other file it declines, so
numba proceeds as usual.  (``NUMBA_CACHE_LOCATOR_CLASSES``, if set, replaces numba's list and this
rule with it.)

Processes that share a cache directory (two robot processes of ``abhsmc demo``, the workers of a parallel
test run) may compile functions of one file at the same time.  numba writes each file atomically but
updates a file's index by read, modify, write: two processes saving different signatures at once would
lose one entry, or point one at the other's machine code.  Importing this module makes that update
exclusive (:func:`_locked_save`, an ``flock`` on ``<index>.lock`` beside the index).
"""

from __future__ import annotations

import functools
import hashlib
import os

from numba.core.caching import CacheImpl, IndexDataCacheFile, _CacheLocator

try:
    import fcntl
except ImportError:  # not POSIX: numba's own, unlocked update
    fcntl = None

#: declared module file -> the files its compiled functions inline (normalised absolute paths)
_INLINES: dict[str, tuple[str, ...]] = {}
#: (path, mtime_ns, size) -> sha256 digest of the file (a file edited while running is re-hashed)
_DIGESTS: dict[tuple[str, int, int], bytes] = {}


def _norm(path: str) -> str:
    return os.path.normcase(os.path.realpath(path))


def stamp_covers(module_file: str, *inlined_files: str) -> None:
    """Declare that the compiled functions of ``module_file`` inline compiled code of ``inlined_files``.

    Call it in the module before its first ``@njit(cache=True)`` (numba fixes a function's stamp when
    it is decorated).  Declaring a file again replaces its list.
    """
    _INLINES[_norm(module_file)] = tuple(_norm(f) for f in inlined_files)


def covered_files(module_file: str) -> tuple[str, ...]:
    """The files whose contents stamp the cache of ``module_file``: itself first, then what it inlines
    (transitively, each once, in declaration order)."""
    out: list[str] = []
    todo = [_norm(module_file)]
    while todo:
        f = todo.pop(0)
        if f not in out:
            out.append(f)
            todo.extend(_INLINES.get(f, ()))
    return tuple(out)


def _digest(path: str) -> bytes:
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size)
    hit = _DIGESTS.get(key)
    if hit is None:
        with open(path, "rb") as fh:
            hit = _DIGESTS[key] = hashlib.sha256(fh.read()).digest()
    return hit


def source_stamp(module_file: str) -> tuple[bytes, ...]:
    """The stamp of the cached functions of ``module_file``: the sha256 of each :func:`covered_files`."""
    return tuple(_digest(f) for f in covered_files(module_file))


class CoveringLocator(_CacheLocator):
    """numba cache locator of a declared module: numba's own locator with a stamp over the inlined files."""

    def __init__(self, inner: _CacheLocator, py_file: str):
        self._inner = inner
        self._py_file = py_file

    def ensure_cache_path(self):
        return self._inner.ensure_cache_path()

    def get_cache_path(self):
        return self._inner.get_cache_path()

    def get_source_stamp(self):
        return source_stamp(self._py_file)

    def get_disambiguator(self):
        return self._inner.get_disambiguator()

    @classmethod
    def from_function(cls, py_func, py_file):
        if _norm(py_file) not in _INLINES:
            return None
        for other in CacheImpl._locator_classes:
            if other is cls:
                continue
            inner = other.from_function(py_func, py_file)
            if inner is not None:
                return cls(inner, py_file)
        return None


if CoveringLocator not in CacheImpl._locator_classes:
    CacheImpl._locator_classes.insert(0, CoveringLocator)


def _locked_save(save):
    """numba's ``IndexDataCacheFile.save`` (read the index, add the entry, write index and data) under an
    exclusive lock of the index, so processes that share the cache directory save one at a time."""

    @functools.wraps(save)
    def locked(self, key, data):
        try:
            fh = open(self._index_path + ".lock", "ab")
        except OSError:  # a directory we cannot write: numba's own saving reports what it can
            return save(self, key, data)
        with fh:
            fcntl.flock(fh, fcntl.LOCK_EX)  # released when the file is closed
            return save(self, key, data)

    locked.exclusive = True
    return locked


if fcntl is not None and not getattr(IndexDataCacheFile.save, "exclusive", False):
    IndexDataCacheFile.save = _locked_save(IndexDataCacheFile.save)


__all__ = ["CoveringLocator", "covered_files", "source_stamp", "stamp_covers"]
