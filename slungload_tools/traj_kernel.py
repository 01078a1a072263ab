"""The simulator's compiled reference sampling: the Lissajous path (eq. (17)) through its time warp.

``compiled_trajectory(traj)`` returns ``traj`` itself unless numba is on
(`slungload_core.jit.ENABLED`) and ``traj`` is a `WarpedTrajectory` of a `LissajousPath`;
then a `CompiledLissajous` whose ``sample(t)`` gives the same `RefJet`, bit for bit: the time
warp ``tau(t)`` stays in Python (`TimeWarp.jet`: its ``r ** n`` is libm's pow in CPython and
repeated multiplication in numba), the path jet (companion.trajectory.paths.LissajousPath.jet),
the tangent heading (companion.trajectory.jet.atan2_jet) and the Faa di Bruno composition
(jet.bell_table, jet.compose) run in `lissajous_rows`, the same operations in the same order.
atan2_jet's complex arithmetic is written out as CPython 3.11 computes it
(``_Py_c_prod``, ``_Py_c_diff``, ``_Py_c_quot`` — Smith's division — with a float or an int
operand converted to ``complex(x, 0.0)`` first), ``math.sin``, ``math.cos`` and
``math.atan2`` are the same libm calls. tests/unit/test_jit_equivalence.py compares the two
on every sample of the paper-lab Lissajous and on the blends; the flights there are
bit-identical with and without the JIT.

Outside (0, duration) — the held hovers — and for every other kind the pure-Python
trajectory answers. The flight app never uses this module (the simulator's hot loop only).
"""

from __future__ import annotations

import math

import numpy as np

from companion.trajectory.jet import bell_table
from companion.trajectory.paths import LissajousPath
from companion.trajectory.reference import JET_ORDER, RefJet
from companion.trajectory.warped import WarpedTrajectory
from slungload_core import jit
from slungload_core.jit import njit

_bell_table = njit(bell_table)  # the jet module's own Faa di Bruno table, compiled (same ops)

_FACT = np.array([float(math.factorial(k)) for k in range(JET_ORDER + 1)])


@njit
def _quot(ar: float, ai: float, br: float, bi: float) -> tuple[float, float]:
    """(ar + i ai) / (br + i bi) as CPython's ``_Py_c_quot`` (Smith's algorithm)."""
    abs_br = -br if br < 0 else br
    abs_bi = -bi if bi < 0 else bi
    if abs_br >= abs_bi:
        if abs_br == 0.0:  # CPython raises ZeroDivisionError; the caller checks z0 first
            return 0.0, 0.0
        ratio = bi / br
        denom = br + bi * ratio
        return (ar + ai * ratio) / denom, (ai - ar * ratio) / denom
    if abs_bi >= abs_br:
        ratio = br / bi
        denom = br * ratio + bi
        return (ar * ratio + ai) / denom, (ai * ratio - ar) / denom
    return math.nan, math.nan


@njit
def _compose(f0: float, f1: float, f2: float, f3: float, f4: float, f5: float, f6: float, B, out, col: int) -> None:
    """companion.trajectory.jet.compose into column ``col`` of ``out`` (7 rows)."""
    out[0, col] = f0
    out[1, col] = f1 * B[0]
    out[2, col] = f1 * B[1] + f2 * B[2]
    out[3, col] = f1 * B[3] + f2 * B[4] + f3 * B[5]
    out[4, col] = f1 * B[6] + f2 * B[7] + f3 * B[8] + f4 * B[9]
    out[5, col] = f1 * B[10] + f2 * B[11] + f3 * B[12] + f4 * B[13] + f5 * B[14]
    out[6, col] = f1 * B[15] + f2 * B[16] + f3 * B[17] + f4 * B[18] + f5 * B[19] + f6 * B[20]


@njit
def lissajous_rows(tau, cruise, w, C, yaw_fixed, positive_b, out) -> bool:
    """The path jet at ``tau`` composed with the warp jet ``w`` (7 floats) unless ``cruise``:
    position rows 0..6 [m/s^k, NED] into ``out[:21]`` (row by row), heading derivatives into
    ``out[21:]``. ``C`` = (b, ax[8], ay[8], az[7], altitude, yaw0, 0!..6!) (`pack`). False
    (``out`` not valid) if the tangent vanishes (atan2_jet raises) or a value is not finite."""
    b = C[0]
    ax = C[1:9]
    ay = C[9:17]
    az = C[17:24]
    altitude = C[24]
    yaw0 = C[25]
    fact = C[26:33]
    P = out[:21].reshape((7, 3))
    Y = out[21:].reshape((7, 1))
    theta = b * tau
    s1 = math.sin(theta)
    c1 = math.cos(theta)
    s2 = 2.0 * s1 * c1
    c2 = c1 * c1 - s1 * s1
    cx = (s1, c1, -s1, -c1, s1, c1, -s1, -c1)
    cy = (s2, c2, -s2, -c2, s2, c2, -s2, -c2)
    cz = (c1, -s1, -c1, s1, c1, -s1, -c1, s1)
    x = np.empty(8)
    y = np.empty(8)
    z = np.empty(7)
    for k in range(8):
        x[k] = ax[k] * cx[k]
        y[k] = ay[k] * cy[k]
    z[0] = az[0] * cz[0] - altitude
    for k in range(1, 7):
        z[k] = az[k] * cz[k]
    yaw = np.zeros(7)
    if yaw_fixed:
        yaw[0] = yaw0
    else:  # atan2_jet(x[1:], y[1:]) with CPython's complex arithmetic
        zr = np.empty(7)
        zi = np.empty(7)
        for j in range(7):
            zr[j], zi[j] = _quot(x[j + 1], y[j + 1], fact[j], 0.0)
        if zr[0] == 0.0 and zi[0] == 0.0:
            return False
        ir, ii = _quot(1.0, 0.0, zr[0], zi[0])
        wr = np.empty(6)
        wi = np.empty(6)
        for k in range(6):
            kk = float(k + 1)
            accr = kk * zr[k + 1] - 0.0 * zi[k + 1]
            acci = kk * zi[k + 1] + 0.0 * zr[k + 1]
            for j in range(1, k + 1):
                pr = zr[j] * wr[k - j] - zi[j] * wi[k - j]
                pi = zr[j] * wi[k - j] + zi[j] * wr[k - j]
                accr = accr - pr
                acci = acci - pi
            wr[k] = accr * ir - acci * ii
            wi[k] = accr * ii + acci * ir
        psi = math.atan2(y[1], x[1])
        if positive_b:
            if psi > 0.5 * math.pi:
                psi -= 2.0 * math.pi
        elif psi < -0.5 * math.pi:
            psi += 2.0 * math.pi
        yaw[0] = psi
        for k in range(6):
            yaw[k + 1] = fact[k] * wi[k]
    if cruise:
        for k in range(7):
            P[k, 0] = x[k]
            P[k, 1] = y[k]
            P[k, 2] = z[k]
            Y[k, 0] = yaw[k]
        return _finite(out)
    B = _bell_table(w[1], w[2], w[3], w[4], w[5], w[6])
    _compose(x[0], x[1], x[2], x[3], x[4], x[5], x[6], B, P, 0)
    _compose(y[0], y[1], y[2], y[3], y[4], y[5], y[6], B, P, 1)
    _compose(z[0], z[1], z[2], z[3], z[4], z[5], z[6], B, P, 2)
    _compose(yaw[0], yaw[1], yaw[2], yaw[3], yaw[4], yaw[5], yaw[6], B, Y, 0)
    return _finite(out)


@njit
def _finite(out) -> bool:
    for k in range(out.shape[0]):
        if not math.isfinite(out[k]):
            return False
    return True


def pack(c: dict) -> np.ndarray:
    """`LissajousPath.constants` as `lissajous_rows`' ``C``."""
    yaw0 = 0.0 if c["yaw0"] is None else float(c["yaw0"])
    return np.array([c["b"], *c["ax"], *c["ay"], *c["az"], c["altitude"], yaw0, *_FACT], dtype=np.float64)


class CompiledLissajous:
    """A `WarpedTrajectory` of a `LissajousPath` sampled by `lissajous_rows` (module docstring):
    the same ``sample(t)`` results, the same ``kind``, ``duration``, ``blend_time``."""

    def __init__(self, traj: WarpedTrajectory) -> None:
        path = traj.path
        if not isinstance(path, LissajousPath):
            raise TypeError(f"CompiledLissajous: expected a LissajousPath, got {type(path).__name__}")
        self._traj = traj
        self._warp = traj.warp
        self.kind, self.duration, self.blend_time = traj.kind, traj.duration, traj.blend_time
        c = path.constants()
        self._C, self._fixed, self._positive_b = pack(c), c["yaw0"] is not None, bool(c["positive_b"])

    def sample(self, t: float) -> RefJet:
        """Reference jet at time t [s] (WarpedTrajectory.sample)."""
        t = float(t)
        if not (t > 0.0 and t < self.duration):  # the held hovers, NaN: the Python path
            return self._traj.sample(t)
        cruise, w = self._warp.jet(t)
        out = np.empty(3 * (JET_ORDER + 1) + JET_ORDER + 1)
        if not lissajous_rows(w[0], cruise, w, self._C, self._fixed, self._positive_b, out):
            return self._traj.sample(t)  # its errors
        out.flags.writeable = False
        return RefJet._checked(t, out[:21].reshape(JET_ORDER + 1, 3), out[21:])

def compiled_trajectory(traj):
    """``traj`` sampled by the compiled kernel where one exists (module docstring), else ``traj``."""
    if jit.ENABLED and isinstance(traj, WarpedTrajectory) and isinstance(traj.path, LissajousPath):
        return CompiledLissajous(traj)
    return traj


def warm() -> None:
    """Load (or compile) `lissajous_rows` for both heading modes."""
    C = pack({"b": 1.0, "ax": [1.0] * 8, "ay": [1.0] * 8, "az": [1.0] * 7, "altitude": 1.0, "yaw0": None})
    out = np.empty(3 * (JET_ORDER + 1) + JET_ORDER + 1)
    w = (1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # a tuple, as TimeWarp.jet returns it
    for fixed in (False, True):
        lissajous_rows(0.5, False, w, C, fixed, True, out)
