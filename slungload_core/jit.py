"""Optional ahead-of-use compilation of the simulator's hot loops (numba).

``njit`` is ``numba.njit(cache=True, nogil=True)`` when numba imports and the environment
variable ``SLUNGLOAD_NO_JIT`` is not ``"1"`` (read once, at import); otherwise it is the
identity decorator and the decorated kernels run as plain Python, with the same results.
``ENABLED`` says which.

Bit-identity with the pure-Python reference paths is the contract of every kernel written
with it: no ``fastmath`` (no reassociation, no contraction into fused multiply-adds), the
same operations in the same order as the Python code they replace, and only IEEE-exact
functions (``math.sqrt``) or libm calls the Python path makes too (``math.exp``).
``cache=True`` stores the machine code next to the module (``__pycache__``), so only the
first process after an install or an edit compiles (without a writable ``__pycache__`` numba
uses ``~/.cache``/``NUMBA_CACHE_DIR``; with neither, each process compiles); kernels must be
top-level functions with scalar / array arguments (numba does not cache closures).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

ENABLED = False
_njit: Any = None
if os.environ.get("SLUNGLOAD_NO_JIT", "") != "1":
    try:
        import numba as _numba
    except ImportError:  # the companion runs without numba: pure Python, identical results
        pass
    else:
        _njit = _numba.njit
        ENABLED = True


def njit(fn: F) -> F:
    """Compile ``fn`` with numba (cached, nogil, no fastmath) if ``ENABLED``, else return it."""
    if _njit is None:
        return fn
    try:
        out: F = _njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # no writable cache location (numba: "cannot cache function"): compile per process
        out = _njit(nogil=True)(fn)
    return out
