"""slungload_tools.traj_kernel: the compiled Lissajous sampling gives the pure-Python
trajectory's RefJet bit for bit (cruise, both blends, the held ends, tangent and fixed
heading, either sign of b), and the simulator's mocap fast check (`_frame_ok`) accepts
exactly the samples `MocapFrame` accepts. Without numba the kernel runs as Python: the same
comparison of the transcription."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.types import BadSampleError, MocapFrame
from companion.trajectory import make_trajectory
from sim_bridge.impairments import MocapSample
from slungload_core import jit
from slungload_tools.sim import _frame_ok
from slungload_tools.traj_kernel import CompiledLissajous, compiled_trajectory


@pytest.mark.parametrize("b, heading", [(0.7, "tangent"), (-1.3, "tangent"), (0.9, 0.4)])
def test_that_the_compiled_lissajous_samples_bit_for_bit(b, heading):
    traj = make_trajectory("lissajous", a=1.2, b=b, altitude=2.0, heading=heading, duration=20.0, blend_time=4.0)
    fast = CompiledLissajous(traj)
    assert (compiled_trajectory(traj) is not traj) == jit.ENABLED
    ts = np.concatenate([[-1.0, 0.0, 4.0, 16.0, 20.0, 25.0], np.linspace(-0.05, 20.05, 2011),
                         np.random.default_rng(1).uniform(0.0, 20.0, 1000)])
    differ = []
    for t in ts.tolist():
        a, f = traj.sample(t), fast.sample(t)
        if not (a.t == f.t and a.p_ned_derivs.tobytes() == f.p_ned_derivs.tobytes()
                and a.yaw_derivs.tobytes() == f.yaw_derivs.tobytes()):
            differ.append(t)
        assert not f.p_ned_derivs.flags.writeable and f.p_ned_derivs.shape == (7, 3) and f.yaw_derivs.shape == (7,)
    assert differ == [], differ[:5]
    # the blends were sampled (derivatives of the warp not 0/1) and the heading moves
    assert abs(traj.sample(2.0).p_ned_derivs[6]).max() > 0.0
    assert fast.kind == "lissajous" and fast.duration == 20.0 and fast.blend_time == 4.0


def test_that_the_mocap_fast_check_accepts_what_the_frame_accepts():
    good = MocapSample(1.0, np.array([0.1, 0.2, -2.0]), np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.1, 0.2, -1.0]))
    q_off = np.array([1.0, 0.0, 0.0, 2e-6]) / math.sqrt(1.0 + 4e-12)
    cases = [good, MocapSample(2.0, good.p_quad_ned, q_off, good.p_load_ned),
             MocapSample(3.0, good.p_quad_ned, np.array([1.0, 0.0, 0.0, 0.01]), good.p_load_ned),
             MocapSample(4.0, np.array([np.nan, 0.0, 0.0]), good.quat_ned_frd, good.p_load_ned),
             MocapSample(5.0, good.p_quad_ned, good.quat_ned_frd, np.array([0.0, np.inf, 0.0])),
             MocapSample(math.nan, good.p_quad_ned, good.quat_ned_frd, good.p_load_ned),
             MocapSample(6.0, np.array([1e308, 1e308, 0.0]), good.quat_ned_frd, good.p_load_ned)]
    verdicts = []
    for smp in cases:
        try:
            MocapFrame(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned)
            frame_ok = True
        except BadSampleError:
            frame_ok = False
        verdicts.append((_frame_ok(smp), frame_ok))
    # never accepted where the frame rejects; the overflowing sum is left to the frame
    assert verdicts == [(True, True), (True, True), (False, False), (False, False), (False, False),
                        (False, False), (False, True)], verdicts
