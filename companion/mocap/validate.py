"""Per-sample conversion and validation of mocap poses (the first stage after the wire).

Input: `companion.mocap.zenoh_source.PoseSample` (sender's frames, decoded, finite). Output:
`ValidSample` in world NED / body FRD with a unit (w, x, y, z) quaternion, or None with the
rejection counted in `SampleValidator.rejected` under one of `REJECT_REASONS`.

Frames (``cfg.frame``): ``"enu"`` (ROS REP-103: world ENU, body FLU, as a ROS 2 mocap driver
seen through zenoh-bridge-ros2dds publishes) is converted to NED/FRD; ``"ned"`` (a mocap that
already publishes NED/FRD) is taken as is. Either way the message's quaternion order
(x, y, z, w) becomes (w, x, y, z). The maps are `slungload_core.frames` (the only place with them),
read off on the basis vectors at import and applied here with plain floats: one call of the
numpy functions costs more than the whole per-sample budget
(tests/unit/mocap/test_validate.py checks both agree). The load is a point: its orientation is
ignored (drivers send anything there).

Checks, in this order (the first failing one is counted; each sample counts once). Every
number is bounded before any arithmetic, so nothing here can overflow or raise on a sample
that decodes (issue #13: positions >= 1e154 used to raise OverflowError from the squared
distance):

0. ``malformed``: not a sample at all (a position that is not 3 numbers, a quaternion that is
   not 4, a stamp that is not a number, an unhashable body: a replayed or hand-made
   `PoseSample`; the wire decoder never produces one).
1. ``unknown_body``: not ``cfg.quad_body`` / ``cfg.load_body`` (e.g. another vehicle's).
2. ``non_finite``: NaN/inf in stamp, arrival time or pose (the decoder already drops those
   as malformed ``non_finite``; `MocapInput.stats` adds both into this key).
3. ``bad_stamp``: ``|stamp|`` or ``|t_arrival|`` beyond `MAX_ABS_STAMP_S` (2^31 s: the int32
   seconds of a ROS stamp; nothing on the wire can be larger, and a monotonic companion clock
   is far below it). Negative stamps inside the range are legal ROS times and pass.
4. ``implausible_position``: a coordinate beyond ``cfg.max_position_m`` (default 1e4 m: no
   arena is 10 km across).
5. ``bad_quaternion`` (vehicle only): a component beyond 2 in magnitude (no unit quaternion
   has one), or ``|‖q‖ - 1| > cfg.quat_tol``; smaller errors are normalized away.
6. ``non_monotonic_stamp``: stamp not after the body's last accepted stamp (duplicates too).
   Clock-reset policy: ``cfg.stamp_reset_n`` consecutive non-monotonic samples of a body whose
   stamps increase among themselves are a new mocap timeline (the host's clock was stepped
   back): the last one is accepted, the clock sync is reset, ``stamp_resets`` counts. A lone
   old stamp (a replayed or delayed packet) never is, and neither is a run while the old
   track is alive (``rival_track``, below).
7. ``jump``: ``‖p - p_last‖ > cfg.max_speed_m_s * (stamp - stamp_last) + cfg.jump_margin_m``
   against the body's last accepted position. Relocation policy: ``cfg.relocate_n``
   consecutive jumped samples that are consistent with EACH OTHER under the same speed rule
   are a real relocation (a re-identified marker set, a tracking restart, a mocap re-origin):
   the last one is accepted and ``relocations`` counts, so a teleport costs ``relocate_n - 1``
   samples (or the silence window, below) instead of locking the body out for good; isolated
   or scattered outliers never relocate.

   ``rival_track``: a relocation or clock-reset run that is complete while the old track is
   still ALIVE. Both policies take over only once the old track has produced no accepted
   sample for the silence window (arrival times, companion clock)

       window = max(cfg.relocate_silence_s, (n - 1/2) * dt_track),

   n = ``relocate_n`` (relocation) or ``stamp_reset_n`` (clock reset), dt_track = the body's
   own interval between accepted samples (a moving average; a gap at most doubles it per
   sample). A real relocation or re-origin stops the old track at once, so its n-th sample
   arrives n intervals after the old track's last one and passes; a second, consistent stream
   (a flood of fake poses on the body's key, a second publisher) interleaved with the real
   body, which keeps being accepted, never does: its run goes on being refused as
   ``rival_track`` and the real samples go on being accepted. (The limit: a rival that starts
   while the real body is unseen for the window, e.g. occluded, takes over as a relocation
   would. zenoh 1.x gives a subscriber no publisher identity unless the publisher sets
   ``source_info``, which ROS bridges and this project's publishers do not: the validator
   cannot tell two publishers apart otherwise.)
8. ``future_stamp``: the clock sync held the sample (its stamp is further ahead of the
   companion clock than any delivery could explain: `ClockSync.observe`).
9. ``stale``: age on the companion clock (`ClockSync.age` at arrival) beyond
   ``cfg.max_age_s``.

Samples passing 0-7 feed the clock sync (so stale-but-plausible samples let it recover from a
backward clock step); a rejected sample never changes a body's track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from companion.mocap.clocksync import ClockSync
from slungload_core import frames

if TYPE_CHECKING:                                      # pragma: no cover
    from companion.mocap.input import MocapInputConfig
    from companion.mocap.zenoh_source import PoseSample

REJECT_REASONS = ("unknown_body", "malformed", "non_finite", "bad_stamp", "implausible_position",
                  "bad_quaternion", "non_monotonic_stamp", "jump", "rival_track", "future_stamp",
                  "stale")
MAX_ABS_STAMP_S = 2.0 ** 31          # [s] |stamp| and |t_arrival| beyond: "bad_stamp"
_DT_ALPHA = 0.2                      # [-] moving-average weight of a track's sample interval
KINDS = ("quad", "load")
_isfinite = math.isfinite
_sqrt = math.sqrt


def _probe(fn, n: int) -> tuple[tuple[float, ...], ...]:
    """Rows of the matrix of the linear map ``fn`` (R^n -> R^n), read off the basis."""
    cols = [np.asarray(fn(np.eye(n)[j]), dtype=float).tolist() for j in range(n)]
    return tuple(tuple(cols[j][i] for j in range(n)) for i in range(n))


# p_ned = P @ p_wire; q_ned_frd (w, x, y, z) = Q @ q_wire (x, y, z, w)
_MAPS = {
    "enu": (_probe(frames.p_ned_from_enu, 3),
            _probe(lambda q: frames.quat_ned_frd_from_enu_flu(frames.quat_wxyz_from_xyzw(q)), 4)),
    "ned": (_probe(lambda p: p, 3), _probe(frames.quat_wxyz_from_xyzw, 4)),
}


def position_ned(p, frame: str) -> tuple[float, float, float]:
    """Wire position (3 floats, world ``frame``) -> NED [m] as a float tuple."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = _MAPS[frame][0]
    x, y, z = p
    return (a0 * x + a1 * y + a2 * z, b0 * x + b1 * y + b2 * z, c0 * x + c1 * y + c2 * z)


def quat_ned_frd(q_xyzw, frame: str) -> tuple[float, float, float, float]:
    """Wire quaternion (x, y, z, w) (``frame`` world/body) -> (w, x, y, z) NED<-FRD, not
    normalized (the maps preserve the norm)."""
    r0, r1, r2, r3 = _MAPS[frame][1]
    a, b, c, d = q_xyzw
    return (r0[0] * a + r0[1] * b + r0[2] * c + r0[3] * d,
            r1[0] * a + r1[1] * b + r1[2] * c + r1[3] * d,
            r2[0] * a + r2[1] * b + r2[2] * c + r2[3] * d,
            r3[0] * a + r3[1] * b + r3[2] * c + r3[3] * d)


@dataclass(frozen=True, slots=True)
class ValidSample:
    """One accepted sample, converted.

    kind: "quad" or "load"; stamp_s: capture stamp [s] on the MOCAP clock;
    p_ned: position [m] world NED; quat_ned_frd: (w, x, y, z) unit, NED<-FRD, for the vehicle,
    None for the load; t_arrival: arrival [s] on the companion clock.
    """

    kind: str
    stamp_s: float
    p_ned: tuple[float, float, float]
    quat_ned_frd: tuple[float, float, float, float] | None
    t_arrival: float


class _Track:
    """A body's last accepted sample, its sample interval and the runs of suspicious samples
    after it."""

    __slots__ = ("stamp", "p", "t_seen", "dt", "cand_p", "cand_stamp", "cand_n", "back_stamp",
                 "back_n")

    def __init__(self) -> None:
        self.stamp: float | None = None
        self.p: tuple[float, float, float] | None = None
        self.t_seen: float | None = None                       # arrival of the last accepted
        self.dt: float | None = None                           # [s] accepted-sample interval
        self.cand_p: tuple[float, float, float] | None = None  # relocation candidate run
        self.cand_stamp = 0.0
        self.cand_n = 0
        self.back_stamp = 0.0                                  # backward-stamp run
        self.back_n = 0


class SampleValidator:
    """Converts and checks `PoseSample`s (see module docstring) for one vehicle.

    Args:
        cfg: a `companion.mocap.input.MocapInputConfig` (bodies, frame, thresholds).
        clock_sync: the shared `ClockSync` (fed here, used for ages).

    Counters: received / accepted ({kind: n}), rejected ({reason: n}, all `REJECT_REASONS`
    keys; "malformed" counts only samples that are not samples, the wire layer counts its
    own), relocations, stamp_resets, last_seen ({kind: arrival [s] companion clock of the last
    accepted sample, or None}). Not thread-safe: the caller serializes.
    """

    def __init__(self, cfg: "MocapInputConfig", clock_sync: ClockSync) -> None:
        self._kinds = {cfg.quad_body: "quad", cfg.load_body: "load"}
        self._frame = cfg.frame
        self._P, self._Q = _MAPS[cfg.frame]
        self._vmax, self._margin = float(cfg.max_speed_m_s), float(cfg.jump_margin_m)
        self._qtol, self._max_age = float(cfg.quat_tol), float(cfg.max_age_s)
        self._pmax = float(cfg.max_position_m)
        self._silence = float(cfg.relocate_silence_s)
        self._relocate_n, self._reset_n = cfg.relocate_n, cfg.stamp_reset_n
        self.clock_sync = clock_sync
        self._tracks = {k: _Track() for k in KINDS}
        self.received = dict.fromkeys(KINDS, 0)
        self.accepted = dict.fromkeys(KINDS, 0)
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.last_seen: dict[str, float | None] = dict.fromkeys(KINDS)
        self.relocations = self.stamp_resets = 0

    def check(self, s: "PoseSample") -> ValidSample | None:
        """The converted sample, or None (rejection counted). Never raises on any object with
        a `PoseSample`'s attributes (a missing attribute is the caller's bug)."""
        try:
            kind = self._kinds.get(s.body)
        except TypeError:                                  # an unhashable body
            self._reject("malformed")
            return None
        if kind is None:
            self._reject("unknown_body")
            return None
        self.received[kind] += 1
        try:
            stamp, t_arr = s.stamp_s, s.t_arrival
            x, y, z = s.p_enu               # the wire position (ENU unless cfg.frame == "ned")
            a = b = c = d = 0.0
            if kind == "quad":
                a, b, c, d = s.q_enu_flu_xyzw
            finite = (_isfinite(stamp) and _isfinite(t_arr) and _isfinite(x) and _isfinite(y)
                      and _isfinite(z) and _isfinite(a) and _isfinite(b) and _isfinite(c)
                      and _isfinite(d))
        except (TypeError, ValueError, OverflowError):     # not numbers / wrong arity
            self._reject("malformed")
            return None
        if not finite:
            self._reject("non_finite")
            return None
        if not (-MAX_ABS_STAMP_S <= stamp <= MAX_ABS_STAMP_S
                and -MAX_ABS_STAMP_S <= t_arr <= MAX_ABS_STAMP_S):
            self._reject("bad_stamp")
            return None
        pm = self._pmax
        if not (-pm <= x <= pm and -pm <= y <= pm and -pm <= z <= pm):
            self._reject("implausible_position")
            return None
        q = None
        if kind == "quad":
            if not (-2.0 <= a <= 2.0 and -2.0 <= b <= 2.0 and -2.0 <= c <= 2.0
                    and -2.0 <= d <= 2.0):
                self._reject("bad_quaternion")
                return None
            n = _sqrt(a * a + b * b + c * c + d * d)
            if not abs(n - 1.0) <= self._qtol:             # also n == 0 (qtol < 1)
                self._reject("bad_quaternion")
                return None
            r0, r1, r2, r3 = self._Q
            k = 1.0 / n
            q = ((r0[0] * a + r0[1] * b + r0[2] * c + r0[3] * d) * k,
                 (r1[0] * a + r1[1] * b + r1[2] * c + r1[3] * d) * k,
                 (r2[0] * a + r2[1] * b + r2[2] * c + r2[3] * d) * k,
                 (r3[0] * a + r3[1] * b + r3[2] * c + r3[3] * d) * k)
        stamp, t_arr = float(stamp), float(t_arr)
        (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = self._P
        p = (float(p00 * x + p01 * y + p02 * z), float(p10 * x + p11 * y + p12 * z),
             float(p20 * x + p21 * y + p22 * z))

        tr = self._tracks[kind]
        clock_reset = relocated = False
        last = tr.stamp
        if last is not None and not stamp > last:
            if tr.back_n and stamp > tr.back_stamp:
                tr.back_n += 1
            else:
                tr.back_n = 1
            tr.back_stamp = stamp
            if tr.back_n < self._reset_n:
                self._reject("non_monotonic_stamp")
                return None
            if not self._silent(tr, t_arr, self._reset_n):
                self._reject("rival_track")
                return None
            clock_reset = True
        elif tr.back_n:
            tr.back_n = 0
        if not clock_reset and tr.p is not None and last is not None:
            # all terms bounded (|p| <= max_position_m, |stamp| <= 2^31): no overflow; lim may
            # be inf for an absurd max_speed_m_s, which compares fine
            lim = self._vmax * (stamp - last) + self._margin
            lx, ly, lz = tr.p
            ex, ey, ez = p[0] - lx, p[1] - ly, p[2] - lz
            if ex * ex + ey * ey + ez * ez > lim * lim:
                cp = tr.cand_p
                if cp is not None and stamp > tr.cand_stamp:
                    lim_c = self._vmax * (stamp - tr.cand_stamp) + self._margin
                    fx, fy, fz = p[0] - cp[0], p[1] - cp[1], p[2] - cp[2]
                    near = fx * fx + fy * fy + fz * fz <= lim_c * lim_c
                else:
                    near = False
                tr.cand_n = tr.cand_n + 1 if near else 1
                tr.cand_p, tr.cand_stamp = p, stamp
                if tr.cand_n < self._relocate_n:
                    self._reject("jump")
                    return None
                if not self._silent(tr, t_arr, self._relocate_n):
                    self._reject("rival_track")
                    return None
                relocated = True

        cs = self.clock_sync
        if clock_reset:
            cs.reset()
        if not cs.observe(stamp, t_arr):
            self._reject("future_stamp")
            return None
        if cs.age(stamp, t_arr) > self._max_age:
            self._reject("stale")
            return None

        seen = tr.t_seen
        if seen is not None and t_arr > seen:
            gap, dt = t_arr - seen, tr.dt
            if dt is None:
                tr.dt = gap
            else:                                          # a gap at most doubles it
                tr.dt = dt + _DT_ALPHA * (min(gap, 2.0 * dt) - dt)
        tr.stamp, tr.p, tr.t_seen = stamp, p, t_arr
        tr.cand_p, tr.cand_n, tr.back_n = None, 0, 0
        if relocated:
            self.relocations += 1
        if clock_reset:
            self.stamp_resets += 1
        self.accepted[kind] += 1
        self.last_seen[kind] = t_arr
        return ValidSample(kind, stamp, p, q, t_arr)

    def _silent(self, tr: _Track, t_arr: float, n: int) -> bool:
        """Has the old track gone without an accepted sample for the silence window (module
        docstring, ``rival_track``) at arrival ``t_arr``?"""
        seen = tr.t_seen
        if seen is None:
            return True
        w = self._silence
        if tr.dt is not None:
            w = max(w, (n - 0.5) * tr.dt)
        return t_arr - seen >= w

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1
