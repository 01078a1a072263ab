"""slungload_tools.law_jit's policy and safety net, without compiling a law (the 60 s flight
with the compiled law is tests/unit/test_jit_equivalence.py): an uncached law is not compiled
by default and leaves no file behind; ``SLUNGLOAD_JIT_LAW=0`` keeps the Python law; a frozen
dispatcher called with other argument types runs the Python law (counted); the node-graph
controller refuses another law function."""

from __future__ import annotations

import numpy as np
import pytest

from companion.control.slungload import SlungLoadController
from companion.runtime.controller_setup import make_controller
from slungload_core import jit
from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_tools import law_jit


def _controller() -> SlungLoadController:
    ctrl = make_controller(load_config([profile_path("paper-lab"), trajectory_path("lissajous")]), "slungload")
    assert isinstance(ctrl, SlungLoadController) and ctrl.law_source is not None
    return ctrl


def test_that_an_uncached_law_is_not_compiled_by_default(tmp_path, monkeypatch):
    monkeypatch.setenv("SLUNGLOAD_JIT_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("SLUNGLOAD_JIT_LAW", raising=False)
    monkeypatch.setattr(law_jit, "_LOADED", {})  # not the laws this process's earlier flights loaded
    ctrl = _controller()
    python = ctrl.law_fn
    got = law_jit.compile_law(ctrl)
    assert got == ("not cached" if jit.ENABLED else "off")
    assert ctrl.law_fn is python and not (tmp_path / "cache").exists()
    monkeypatch.setenv("SLUNGLOAD_JIT_LAW", "0")
    assert law_jit.compile_law(ctrl) == "off" and ctrl.law_fn is python


def test_that_other_argument_types_run_the_python_law():
    numba = pytest.importorskip("numba")
    jf = numba.njit(lambda P, Y, a: P[0, 0] + Y[0] + a)
    assert jf(np.ones((7, 3)), np.ones(7), 1.0) == 3.0
    jf.disable_compile()
    law = law_jit.CompiledLaw(jf, lambda P, Y, a: ("python", a))
    assert law([[1.0] * 3] * 7, [1.0] * 7, 2.0) == 4.0
    assert law([[1.0] * 3] * 7, [1.0] * 7, "x") == ("python", "x")  # a str: not compiled for it
    assert (law.calls, law.fallbacks) == (2, 1)


def test_that_the_node_graph_controller_keeps_its_graph():
    ctrl = _controller()
    graph = SlungLoadController(ctrl.model, ctrl.gains, compiled=False)
    assert graph.law_source is None and graph.law_fn is None
    assert law_jit.compile_law(graph) == "no generated law"
    with pytest.raises(ValueError, match="node graph"):
        graph.use_law(lambda *a: a)
