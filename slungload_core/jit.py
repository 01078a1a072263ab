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

``compile_source`` compiles a generated function (companion.control.jetcode's law, which is
``exec``'d source with no file for numba's cache) through a file in ``source_cache_dir()``
named by the source's hash; slungload_tools.law_jit decides when (``SLUNGLOAD_JIT_LAW``).
Exact or not, kernel by kernel (tests/unit/test_jit_equivalence.py, the 60 s paper-lab
Lissajous): every kernel so far is bit-identical — the plant step, the observer's propagation,
the drag fit (its ``x ** 2`` kept in Python: numba makes ``x*x`` of it, CPython libm's pow),
the Lissajous reference (slungload_tools.traj_kernel: the warp's ``r ** n`` kept in Python)
and the law (its ``x ** ±0.5`` are libm's pow in both).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

ENABLED = False
_njit: Any = None
_numba: Any = None
if os.environ.get("SLUNGLOAD_NO_JIT", "") != "1":
    try:
        import numba
    except ImportError:  # the companion runs without numba: pure Python, identical results
        pass
    else:
        _numba = numba
        _njit = numba.njit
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


# ------------------------------------------------------------- generated source (jetcode)

_SOURCE_HEADER = "import math\n\n_sqrt = math.sqrt\n_sin = math.sin\n_cos = math.cos\n\n\n"


def source_cache_dir() -> Path:
    """Where `compile_source` writes generated sources (numba's cache goes beside them, in
    ``__pycache__``): ``SLUNGLOAD_JIT_CACHE``, else ``$XDG_CACHE_HOME/slungload/jit``, else
    ``~/.cache/slungload/jit``."""
    env = os.environ.get("SLUNGLOAD_JIT_CACHE", "")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME", "") or str(Path.home() / ".cache")
    return Path(base) / "slungload" / "jit"


def compile_source(name: str, source: str, *, compile_missing: bool) -> tuple[Callable[..., Any] | None, str]:
    """``def name(...)`` in ``source`` (plain Python using ``_sqrt``, ``_sin``, ``_cos``: what
    companion.control.jetcode generates) compiled by numba through a file, so numba's cache
    works: the source goes to ``source_cache_dir()/<name>_<sha256 of source>.py`` (written once,
    never rewritten) and is imported from there. Returns (the dispatcher, "cached") when numba's
    cache holds it, (dispatcher, "compile") when it does not and ``compile_missing`` (the first
    call compiles, seconds for a control law), else (None, why); (None, why) also without
    numba (`ENABLED` False) or a writable cache directory. The caller calls it once with
    representative arguments (loads or compiles) before using it in a loop."""
    if _njit is None:
        return None, "jit off"
    key = hashlib.sha256((_SOURCE_HEADER + source + str(getattr(_numba, "__version__", ""))).encode()).hexdigest()[:20]
    folder = source_cache_dir()
    path = folder / f"{name}_{key}.py"
    if not compile_missing and not path.exists():
        return None, "not cached"  # (no file written for a law that is not compiled)
    try:
        if not path.exists():
            folder.mkdir(parents=True, exist_ok=True)
            tmp = folder / f".{path.name}.{os.getpid()}.tmp"
            tmp.write_text(_SOURCE_HEADER + source)
            os.replace(tmp, path)
    except OSError as exc:
        return None, f"no writable cache directory ({exc})"
    cached = any((folder / "__pycache__").glob(f"{path.stem}.{name}-*.nbi"))
    if not cached and not compile_missing:
        return None, "not cached"
    spec = importlib.util.spec_from_file_location(f"_slungload_jit_{name}_{key}", path)
    if spec is None or spec.loader is None:
        return None, f"cannot import {path}"
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # numba's cache names the function's module: it must be importable
    spec.loader.exec_module(module)
    try:
        fn = _njit(cache=True, nogil=True)(getattr(module, name))
    except RuntimeError as exc:  # numba: "cannot cache function"
        return None, f"numba cannot cache it ({exc})"
    return fn, "cached" if cached else "compile"
