"""Optional JIT compilation.

Pure numeric kernels (dynamics, controller) are written in the subset of Python that numba
compiles. ``jitable`` marks a helper that stays a plain Python function when called from Python
and is compiled when called from a compiled kernel; ``kernel`` compiles a whole loop. Without
numba (or with ``USVLINK_NO_JIT=1``) both are the identity, so everything still runs, slower, in
pure Python.

numba's on-disk cache does not notice when a helper in another module changes, so compiled
kernels are cached in a directory keyed by a hash of every source file of both packages.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("USVLINK_NO_JIT", "") not in ("", "0")

try:  # pragma: no cover - exercised by whichever environment runs the tests
    if _DISABLED:
        raise ImportError("disabled by USVLINK_NO_JIT")
    import numba
    from numba.extending import register_jitable

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

_cache_dir_set = False


def _source_hash() -> str:
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for package in ("usvlink", "sitl"):
        for path in sorted((root / package).rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _use_keyed_cache_dir() -> None:
    global _cache_dir_set
    if _cache_dir_set or os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    numba.config.CACHE_DIR = str(base / "usvlink" / f"numba-{_source_hash()}")  # type: ignore[attr-defined]
    _cache_dir_set = True


def jitable(fn: F) -> F:
    """A helper callable from Python as is, and compiled inside a kernel."""
    if HAVE_NUMBA:
        return register_jitable(fn)
    return fn


def kernel(fn: F) -> F:
    """A compiled (cached) loop when numba is present, the plain function otherwise."""
    if HAVE_NUMBA:
        _use_keyed_cache_dir()
        return numba.njit(cache=True, nogil=True)(fn)  # type: ignore[return-value]
    return fn
