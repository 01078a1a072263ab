"""The simulator's compiled control law: the slung-load law's generated source
(companion.control.jetcode, `SlungLoadController.law_source`) compiled by numba through
`slungload_core.jit.compile_source` (a file in the JIT cache, so numba's on-disk cache works),
and the controller switched to it (`SlungLoadController.use_law`). companion/control stays pure:
the file and the compiler live here and in slungload_core.jit, never in the controller.

Exactness: the generated code is straight-line float arithmetic, ``math.sqrt``/``sin``/``cos``
and ``x ** 0.5`` / ``x ** -0.5`` — numba calls libm's ``pow`` for these as CPython does (no
fastmath, so LLVM rewrites neither), so the law gives the same bits; tests/unit/test_jit_equivalence.py
flies the 60 s paper-lab Lissajous with it and requires every metric and log column equal
to the pure-Python run.

When (``SLUNGLOAD_JIT_LAW``, read per controller): unset — the compiled law only when
numba's cache already holds this source (a law compiles in ~4–7 s, which a single flight never
earns back: ~20 µs saved per control step); ``compile`` — compile it when it is not cached
(then every later flight with the same law, i.e. the same model and gains, loads it in
milliseconds: a benchmark, a sweep over seeds, latencies, wind or noise); ``0`` — never.
Either way the dispatcher is loaded or compiled here, at construction, never in the control
loop, and frozen (``disable_compile``): arguments of other types (none are expected) run the
Python law for that call.
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from companion.control.slungload import SlungLoadController
from slungload_core import jit

_LOADED: dict[str, Any] = {}  # source → frozen dispatcher, per process (a sweep worker's cases)


def _warm_args(fn: Any) -> list[Any]:
    """Arguments of the generated law's types (a hanging load, hover force): its first call."""
    P = np.zeros((7, 3))
    P[0] = (0.0, 0.0, -2.0)
    vec = {"x0": (0.0, 0.0, -2.0), "q0": (0.0, 0.0, 1.0), "c_Fc": (0.0, 0.0, -20.0), "c_v": (0.0, 0.0, 9.81)}
    out: list[Any] = []
    for name in inspect.signature(fn.py_func).parameters:
        if name == "P":
            out.append(P)
        elif name == "Y":
            out.append(np.zeros(7))
        elif name in ("dL", "dQ"):
            out.append(-0.0)
        else:
            out.append(vec.get(name, (0.0, 0.0, 0.0)))
    return out


class CompiledLaw:
    """The generated law's signature with P, Y as lists (what `SlungLoadController.update`
    passes), evaluated by the compiled dispatcher; counts the calls and the Python fallbacks."""

    def __init__(self, compiled: Any, python: Callable[..., Any]) -> None:
        self._jf, self._py = compiled, python
        self.calls = self.fallbacks = 0

    def __call__(self, P: Any, Y: Any, *rest: Any) -> Any:
        self.calls += 1
        try:
            return self._jf(np.array(P), np.array(Y), *rest)
        except TypeError:  # argument types the frozen dispatcher was not compiled for
            self.fallbacks += 1
            return self._py(P, Y, *rest)


def compile_law(ctrl: object) -> str:
    """Switch ``ctrl`` (a `SlungLoadController` with a generated law) to the compiled law where
    the policy allows (module docstring); returns what happened: ``compiled`` (this call
    compiled it), ``cached`` (loaded), or why not."""
    if not isinstance(ctrl, SlungLoadController):
        return "not the slung-load law"
    source = ctrl.law_source
    if source is None:
        return "no generated law"
    mode = os.environ.get("SLUNGLOAD_JIT_LAW", "")
    if mode == "0" or not jit.ENABLED:
        return "off"
    python = ctrl.law_fn
    assert python is not None
    jf: Any = _LOADED.get(source)
    how = "loaded"
    if jf is None:
        got, how = jit.compile_source("slungload_law", source, compile_missing=mode == "compile")
        if got is None:
            return how
        jf = got
        try:
            jf(*_warm_args(jf))
        except Exception as exc:  # noqa: BLE001 - any failure keeps the Python law
            return f"warm-up failed ({type(exc).__name__}: {exc})"
        jf.disable_compile()
        _LOADED[source] = jf
        how = "compiled" if how == "compile" else "cached"
    ctrl.use_law(CompiledLaw(jf, python))
    return how
