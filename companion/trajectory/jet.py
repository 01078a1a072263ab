"""Derivative jets: Faa di Bruno composition and the angle of a planar curve.

A *jet* here is the tuple ``(f, f', f'', ..., f^(6))`` of a scalar function's value and
time derivatives at one instant, as plain Python floats (this module sits on the
trajectory hot path, called at up to 1 kHz; see DESIGN.md §3 on numpy overhead).

Composition.  For ``h(t) = f(g(t))`` Faa di Bruno's formula gives, for n >= 1,

    h^(n)(t) = sum_{k=1..n} f^(k)(g(t)) * B_{n,k}(g'(t), g''(t), ..., g^(n-k+1)(t)),

with ``B_{n,k}`` the partial exponential Bell polynomials.  The table of ``B_{n,k}`` depends
only on the inner function, so it is computed once per sample (:func:`bell_table`) and
shared by every outer function composed with the same inner one (the three position axes
and the heading all compose with the same time warp ``tau(t)``).

* :func:`bell_table` / :func:`compose` — fixed order 6, unrolled (fast path).
* :func:`bell_polynomials` / :func:`compose_any_order` — the textbook recurrence for any
  order; the reference that the unrolled versions are tested against.
* :func:`atan2_jet` — jet of the unwrapped angle ``atan2(v, u)`` of a planar vector given the
  jets of ``u`` and ``v``, through the complex logarithmic derivative
  ``psi' = Im(z'/z)`` with ``z = u + i v`` (truncated Taylor-series division).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

MAX_ORDER = 6
"""Highest derivative order carried by the fixed-order functions."""

_FACTORIAL = tuple(float(math.factorial(k)) for k in range(MAX_ORDER + 1))


def bell_table(
    d1: float, d2: float, d3: float, d4: float, d5: float, d6: float
) -> tuple[float, ...]:
    """Partial Bell polynomials ``B_{n,k}(d1, ..., d6)`` for 1 <= k <= n <= 6.

    ``d1..d6`` are the derivatives 1..6 of the inner function.  Returns a flat tuple of 21
    entries in the order ``B11, B21, B22, B31, B32, B33, ..., B61, ..., B66`` (row n holds
    k = 1..n), ready for :func:`compose`.
    """
    d1_2 = d1 * d1
    d1_3 = d1_2 * d1
    d1_4 = d1_3 * d1
    d2_2 = d2 * d2
    return (
        d1,
        d2, d1_2,
        d3, 3.0 * d1 * d2, d1_3,
        d4, 4.0 * d1 * d3 + 3.0 * d2_2, 6.0 * d1_2 * d2, d1_4,
        d5, 5.0 * d1 * d4 + 10.0 * d2 * d3, 10.0 * d1_2 * d3 + 15.0 * d1 * d2_2,
        10.0 * d1_3 * d2, d1_4 * d1,
        d6, 6.0 * d1 * d5 + 15.0 * d2 * d4 + 10.0 * d3 * d3,
        15.0 * d1_2 * d4 + 60.0 * d1 * d2 * d3 + 15.0 * d2_2 * d2,
        20.0 * d1_3 * d3 + 45.0 * d1_2 * d2_2, 15.0 * d1_4 * d2, d1_4 * d1_2,
    )


def compose(f: Sequence[float], bell: Sequence[float]) -> tuple[float, ...]:
    """Jet of ``h = f o g`` up to order 6 (Faa di Bruno).

    ``f``: the 7 derivatives 0..6 of the outer function *evaluated at g(t)*.
    ``bell``: :func:`bell_table` of the inner function's derivatives 1..6 at t.
    Returns ``(h, h', ..., h^(6))``; ``h = f[0]``.
    """
    f0, f1, f2, f3, f4, f5, f6 = f
    (b11,
     b21, b22,
     b31, b32, b33,
     b41, b42, b43, b44,
     b51, b52, b53, b54, b55,
     b61, b62, b63, b64, b65, b66) = bell
    return (
        f0,
        f1 * b11,
        f1 * b21 + f2 * b22,
        f1 * b31 + f2 * b32 + f3 * b33,
        f1 * b41 + f2 * b42 + f3 * b43 + f4 * b44,
        f1 * b51 + f2 * b52 + f3 * b53 + f4 * b54 + f5 * b55,
        f1 * b61 + f2 * b62 + f3 * b63 + f4 * b64 + f5 * b65 + f6 * b66,
    )


def bell_polynomials(d: Sequence[float], order: int) -> list[list[float]]:
    """Partial Bell polynomials of any order by the standard recurrence.

    ``d[i-1]`` is the i-th derivative of the inner function (``len(d) >= order``).  Returns
    ``B`` with ``B[n][k] = B_{n,k}`` for 0 <= k <= n <= order, using
    ``B_{0,0} = 1`` and ``B_{n,k} = sum_{i=1..n-k+1} C(n-1, i-1) d_i B_{n-i,k-1}``.
    """
    if order < 0 or len(d) < order:
        raise ValueError(f"order: expected 0 <= order <= len(d) = {len(d)}, got {order}")
    table = [[0.0] * (n + 1) for n in range(order + 1)]
    table[0][0] = 1.0
    for n in range(1, order + 1):
        for k in range(1, n + 1):
            table[n][k] = sum(
                math.comb(n - 1, i - 1) * d[i - 1] * table[n - i][k - 1]
                for i in range(1, n - k + 2)
            )
    return table


def compose_any_order(f: Sequence[float], g: Sequence[float]) -> list[float]:
    """Jet of ``f o g`` of order ``len(g) - 1`` (reference implementation, not hot path).

    ``f``: derivatives 0..n of the outer function at ``g[0]``; ``g``: derivatives 0..n of
    the inner function.  Both of length n + 1.
    """
    if len(f) != len(g):
        raise ValueError(f"f: expected the same length as g ({len(g)}), got {len(f)}")
    order = len(g) - 1
    table = bell_polynomials(g[1:], order)
    return [f[0]] + [
        sum(f[k] * table[n][k] for k in range(1, n + 1)) for n in range(1, order + 1)
    ]


def atan2_jet(u: Sequence[float], v: Sequence[float]) -> tuple[float, ...]:
    """Jet of the angle ``psi = atan2(v, u)`` of the planar vector ``(u, v)``, order 6.

    ``u``, ``v``: derivatives 0..6 of the two components (same independent variable).
    Returns ``(psi, psi', ..., psi^(6))`` with ``psi`` in (-pi, pi] (the caller unwraps the
    value; the derivatives are branch-free).  Requires ``(u[0], v[0]) != (0, 0)``.

    With ``z = u + i v``, ``psi = Im(log z)`` so ``psi' = Im(z'/z)``.  ``z`` and ``z'`` are
    expanded as Taylor series in the step ``h`` (``z_j = z^(j)/j!``), ``w = z'/z`` is found
    by series division ``w_k = (z'_k - sum_{j=1..k} z_j w_{k-j}) / z_0`` and
    ``psi^(k+1) = k! Im(w_k)``.
    """
    fact = _FACTORIAL
    z = [complex(u[j], v[j]) / fact[j] for j in range(MAX_ORDER + 1)]
    z0 = z[0]
    if z0 == 0:
        raise ValueError("u, v: expected a nonzero planar vector (u[0], v[0]), got (0, 0)")
    inv_z0 = 1.0 / z0
    w: list[complex] = []
    for k in range(MAX_ORDER):
        acc = (k + 1) * z[k + 1]
        for j in range(1, k + 1):
            acc -= z[j] * w[k - j]
        w.append(acc * inv_z0)
    return (math.atan2(v[0], u[0]),) + tuple(
        fact[k] * w[k].imag for k in range(MAX_ORDER)
    )
