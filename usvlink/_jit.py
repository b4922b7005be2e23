"""Optional JIT compilation.

Pure numeric kernels (dynamics, controller) are written in the subset of Python that numba
compiles. ``jitable`` marks a helper that stays a plain Python function when called from Python
and is compiled when called from a compiled kernel; ``kernel`` compiles a whole loop. Without
numba both are the identity, so everything still runs (slower) in pure Python.
"""

from __future__ import annotations

import os
from collections.abc import Callable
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


def jitable(fn: F) -> F:
    """A helper callable from Python as is, and compiled inside a kernel."""
    if HAVE_NUMBA:
        return register_jitable(fn)  # type: ignore[no-any-return]
    return fn


def kernel(fn: F) -> F:
    """A compiled (cached) loop when numba is present, the plain function otherwise."""
    if HAVE_NUMBA:
        return numba.njit(cache=True, nogil=True)(fn)  # type: ignore[no-any-return]
    return fn
