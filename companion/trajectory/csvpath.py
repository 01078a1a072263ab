"""User CSV paths: ``trajectory.csv_file`` smoothed into a C^6 piecewise polynomial and flown.

Pure: :func:`parse_csv` takes the file's *text* (the caller reads it; see
``companion.runtime.trajectory_config``), :func:`make_csv_trajectory` the arrays.

File format.  Lines starting with ``#`` and blank lines are ignored.  The first other line is
the header naming the columns ``t, x, y, z`` and optionally ``yaw`` (any order, case and
surrounding spaces ignored, nothing else): t [s] strictly increasing, x, y, z [m] in
``trajectory.frame`` ("ned"; "enu" = x East, y North, z up), yaw [deg] in the same frame (NED:
from North toward East; ENU: from East toward North).  Every row has one finite number per
column.  At least ``MIN_ROWS`` rows.

Smoothing.  The samples are fitted (``polyspline.smoothing_spline``, a KKT least-squares fit
with a small ``int |p^(k)|^2`` penalty) by a degree-7 ("snap") or degree-9 ("crackle")
piecewise polynomial that is C^6 at every knot, with knots every ``KNOT_SPACING_S`` where the
samples are denser than that, else at the samples themselves (at most ``MAX_SEGMENTS``
segments: a longer file gets proportionally wider knots).  A fit that misses a sample by more
than ``FIT_TOL_M`` (a corner too sharp for the knots) is rejected naming the row.

Timing.  The file's own timing is flown, through the C^6 time warp of ``timewarp.py`` with
``trajectory.blend_time`` (> 0) as the start and stop blends: ``t_csv = t_0 + tau(t)``, so
the reference starts and ends at rest with derivatives 1..6 zero, follows the file's clock
shifted by ``blend_time / 2`` in between, and lasts ``span + blend_time`` (``plan_duration``).
The flown reference (blends included) is sampled every ``CHECK_STEP_S`` and rejected, naming
the time and the nearest row, where its speed exceeds ``max_speed`` or its acceleration
``max_accel``.  ``duration`` must be >= ``plan_duration``; the last point is held until then.
Heading: the yaw column if present, else ``trajectory.heading`` (a constant [deg] or
``"tangent"``: the horizontal chord directions between rows, as for waypoints), unwrapped.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from companion.trajectory.polyspline import smoothing_spline
from companion.trajectory.timewarp import TimeWarp
from companion.trajectory.warped import WarpedTrajectory
from companion.trajectory.waypoints import (
    SMOOTHNESS_K,
    PlanTrajectory,
    SplinePath,
    _check_duration,
    _check_limits,
    _heading_rad,
    check_coordinates,
    chord_headings,
    to_ned,
    unwrap_toward,
    yaw_to_ned,
)

MIN_ROWS = 4
KNOT_SPACING_S = 0.5
"""[s] knot spacing of the fit where the samples are denser."""
MAX_SEGMENTS = 300
"""Most polynomial segments of a fit (bounds the dense KKT system, ~4500 unknowns)."""
FIT_TOL_M = 0.02
MIN_DT_S = 1e-4
"""[s] the closest two rows' times may be (a 10 kHz file): closer, the fit's knot spacing h gave
h^7 = 0 and a 0/0 in the penalty (numpy warnings in the trajectory_files fuzz run)."""
"""[m] largest allowed distance of the fitted path from a sample."""
CHECK_STEP_S = 0.01
"""[s] grid of the speed / acceleration check."""
_KEY = "trajectory.csv_file"


def parse_csv(text: str, name: str = _KEY) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(t (N,) [s], xyz (N, 3) [m], yaw (N,) [deg] or None)`` from the CSV text.

    ValueError naming ``name`` and the line on a bad header, a bad or short row, a
    non-finite value, too few rows or times that do not increase.
    """
    header: list[str] | None = None
    rows: list[tuple[int, list[float]]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = [c.lower() for c in cells]
            allowed = {"t", "x", "y", "z", "yaw"}
            if (len(set(header)) != len(header) or not set(header) <= allowed
                    or not {"t", "x", "y", "z"} <= set(header)):
                raise ValueError(f"{name} line {lineno}: expected a header naming the columns "
                                 f"t, x, y, z and optionally yaw, got {line!r}")
            continue
        if len(cells) != len(header):
            raise ValueError(f"{name} line {lineno}: expected {len(header)} values "
                             f"({', '.join(header)}), got {len(cells)}: {line!r}")
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            raise ValueError(f"{name} line {lineno}: expected numbers, got {line!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{name} line {lineno}: expected finite numbers, got {line!r}")
        rows.append((lineno, vals))
    if header is None:
        raise ValueError(f"{name}: empty file; expected a header line t, x, y, z[, yaw] and rows")
    if len(rows) < MIN_ROWS:
        raise ValueError(f"{name}: expected at least {MIN_ROWS} data rows, got {len(rows)}")
    data = np.array([v for _, v in rows])
    col = {c: i for i, c in enumerate(header)}
    t = data[:, col["t"]]
    bad = np.nonzero(np.diff(t) <= 0.0)[0]
    if len(bad):
        i = int(bad[0]) + 1
        raise ValueError(f"{name} line {rows[i][0]}: t = {float(t[i])!r} s does not increase "
                         f"(previous row t = {float(t[i - 1])!r} s); rows must be sorted by time")
    close = np.nonzero(np.diff(t) < MIN_DT_S)[0]
    if len(close):
        i = int(close[0]) + 1
        raise ValueError(f"{name} line {rows[i][0]}: t = {float(t[i])!r} s is within {MIN_DT_S:g} s of the "
                         f"previous row (t = {float(t[i - 1])!r} s); rows must be at least {MIN_DT_S:g} s apart")
    xyz = data[:, [col["x"], col["y"], col["z"]]]
    yaw = data[:, col["yaw"]] if "yaw" in col else None
    return t, xyz, yaw


def _knots(span: float, t: np.ndarray) -> np.ndarray:
    """Fit knots from 0 to span [s] (module doc)."""
    if span / (len(t) - 1) > KNOT_SPACING_S and len(t) - 1 <= MAX_SEGMENTS:
        return np.asarray(t, dtype=np.float64)
    n = min(max(1, math.ceil(span / KNOT_SPACING_S)), MAX_SEGMENTS)
    return np.linspace(0.0, span, n + 1)


def make_csv_trajectory(
    t: npt.ArrayLike, xyz: npt.ArrayLike, yaw_deg: npt.ArrayLike | None = None, *,
    frame: str = "ned", heading: str | float = "tangent", max_speed: float = 0.5,
    max_accel: float = 0.5, smoothness: str = "snap", blend_time: float, duration: float,
    name: str = _KEY,
) -> PlanTrajectory:
    """The smoothed CSV path (module doc) as a :class:`PlanTrajectory` of kind ``"csv"``.

    t [s] (N,), strictly increasing; xyz [m] (N, 3) in ``frame``; yaw_deg [deg] (N,) or None;
    blend_time [s] > 0 and <= the file's span; duration [s] >= span + blend_time.
    """
    if smoothness not in SMOOTHNESS_K:
        raise ValueError(f"trajectory.smoothness: expected 'snap' or 'crackle', got {smoothness!r}")
    k = SMOOTHNESS_K[smoothness]
    vmax, amax = _check_limits(max_speed, max_accel)
    yaw_const = _heading_rad(heading)
    ts = np.asarray(t, dtype=np.float64)
    p_in = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    if len(ts) < MIN_ROWS or len(p_in) != len(ts):
        raise ValueError(f"{name}: expected at least {MIN_ROWS} rows of t, x, y, z, got {len(ts)}")
    if not (np.isfinite(ts).all() and np.isfinite(p_in).all()) or np.any(np.diff(ts) <= 0.0):
        raise ValueError(f"{name}: expected finite values and strictly increasing t")
    if np.any(np.diff(ts) < MIN_DT_S):
        raise ValueError(f"{name}: expected rows at least {MIN_DT_S:g} s apart in t")
    check_coordinates(name, p_in)
    tb = float(blend_time)
    span = float(ts[-1] - ts[0])
    if not (math.isfinite(tb) and 0.0 < tb <= span):
        raise ValueError(f"trajectory.blend_time: kind csv flies the file between a start and a stop "
                         f"blend; expected 0 < blend_time <= the file's span {span:g} s, got {blend_time!r}")
    # before the fit and the speed check (O(span) samples): the plan lasts span + blend_time
    d = _check_duration(duration, span + tb, "CSV path with its blends")
    p = to_ned(p_in, frame)
    if yaw_deg is not None:
        yaw = unwrap_toward([yaw_to_ned(float(y), frame) for y in np.asarray(yaw_deg, float)])
    elif yaw_const is None:
        yaw = unwrap_toward(chord_headings(p))
    else:
        yaw = [yaw_const] * len(ts)
    rel = ts - ts[0]
    values = np.column_stack([p, yaw])
    poly = smoothing_spline(_knots(span, rel), rel, values, degree=2 * k - 1, order=k)
    fitted = np.array([poly.jet(float(x))[c][0] for x in rel for c in range(3)]).reshape(-1, 3)
    miss = np.linalg.norm(fitted - p, axis=1)
    worst = int(np.argmax(miss))
    if miss[worst] > FIT_TOL_M:
        raise ValueError(
            f"{name}: the smoothed path misses row {worst + 1} (t = {ts[worst]:g} s) by "
            f"{miss[worst]:.3f} m > {FIT_TOL_M} m: the path turns too sharply for a C^6 fit; "
            "round the corner or slow it down")
    warp = TimeWarp(span + tb, tb)
    leg = WarpedTrajectory("csv", SplinePath(poly), warp)
    plan = leg.duration
    vp = ap = rp = 0.0
    n = max(2, math.ceil(plan / CHECK_STEP_S))
    for i in range(n + 1):
        tt = plan * i / n
        jet = leg.sample(tt)
        j = jet.p_ned_derivs
        rp = max(rp, abs(float(jet.yaw_derivs[1])))
        v = math.sqrt(float(j[1, 0] ** 2 + j[1, 1] ** 2 + j[1, 2] ** 2))
        a = math.sqrt(float(j[2, 0] ** 2 + j[2, 1] ** 2 + j[2, 2] ** 2))
        for what, val, lim, unit in (("speed", v, vmax, "m/s"), ("acceleration", a, amax, "m/s^2")):
            if val > lim:
                tcsv = float(ts[0] + warp.jet(tt)[1][0])
                row = int(np.argmin(np.abs(ts - tcsv)))
                key = "max_speed" if what == "speed" else "max_accel"
                raise ValueError(
                    f"{name}: cannot be followed: the load's {what} reaches {val:.3f} {unit} at "
                    f"t = {tcsv:g} s of the file (near row {row + 1}, flown at t = {tt:.2f} s) > "
                    f"trajectory.{key} = {lim:g} {unit}; slow the path down (stretch t) or raise "
                    f"trajectory.{key}")
        vp, ap = max(vp, v), max(ap, a)
    out = PlanTrajectory("csv", [(0.0, leg)], d, plan)
    out.rest_times = [0.0, plan]
    inner = poly.knots[1:-1]  # the knots in cruise, t = tau + tb/2 (warp doc)
    out.knot_times = (inner[(inner >= 0.5 * tb) & (inner <= span - 0.5 * tb)] + 0.5 * tb).tolist()
    out.peak_speed, out.peak_accel, out.peak_yaw_rate = vp, ap, rp
    return out
