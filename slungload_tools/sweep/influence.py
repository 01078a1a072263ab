"""Which axes of a sweep decide its outcome: the correlation ratio η² of each axis (issue #12).

For every axis the finished cases are grouped by the axis's value (`bins`): a numeric axis
with more than ``N_BINS`` distinct values (a random axis) into ``N_BINS`` quantile bins of
equal count (equal values always share a bin), fewer distinct values (a grid) and bool,
string and vector axes one group per value.  Over those groups the correlation ratio

    η² = SS_between / SS_total = Σ_g n_g (ȳ_g − ȳ)² / Σ_i (y_i − ȳ)²

is the fraction of the variance of a target ``y`` that the axis's groups explain: 0 when
every group has the same mean, 1 when the axis alone decides ``y``.  The target:

- ``not_completed`` (y = 1 for a case whose exit is not ``completed``, else 0) when some but
  not all finished cases completed;
- else ``load_rmse_rank``: the rank of the load RMSE among the completed cases, scaled to
  [0, 1] (ranks, so one wild case does not decide), over the completed cases (at least 3).

η² over k groups of n cases is about (k − 1)/(n − 1) when the axis does nothing, so a 5-bin
random axis would out-score a 2-value grid by chance; the axes are ranked by the adjusted
``eta2_adj = max(0, 1 − (1 − η²)(n − 1)/(n − k))`` (the ε² of an ANOVA), which is ≈ 0 for
an axis without effect whatever its k.  Both are reported, for each target that is defined.
The score says how much of the outcome an axis's value explains on its own, across the other
axes as they were drawn; it is not a causal effect and not an interaction."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

N_BINS = 5          # quantile bins of a numeric axis with more distinct values than this
MIN_RANKED = 3      # completed cases needed for the load_rmse_rank target
METHOD = ("correlation ratio eta^2 = SS_between / SS_total of the target over the axis's groups (a numeric axis "
          f"with more than {N_BINS} distinct values in {N_BINS} equal-count quantile bins, else one group per "
          "value); target not_completed (1/0) when completion varies, else the load RMSE rank of the completed "
          "cases; axes ranked by eta2_adj = max(0, 1 - (1 - eta2)(n - 1)/(n - k)), k groups of n cases")


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def bins(values: Sequence[Any], n_bins: int = N_BINS) -> tuple[np.ndarray, list[str], bool]:
    """Group ``values`` (one per case): returns each case's group index (0 .. k−1, groups in
    ascending value order for numbers), the groups' labels and whether the groups are ranges
    (quantile bins, labelled ``lo–hi``) rather than single values."""
    if _numeric(values):
        v = np.asarray(values, dtype=float)
        uniq = np.unique(v)
        if uniq.size <= n_bins:
            return np.searchsorted(uniq, v).astype(int), [_fmt(float(u)) for u in uniq], False
        edges = np.unique(np.quantile(v, np.linspace(0.0, 1.0, n_bins + 1)[1:-1]))
        raw = np.searchsorted(edges, v, side="right")
        used = np.unique(raw)  # a heavy tie can empty a bin: number the used ones 0 .. k-1
        codes = np.searchsorted(used, raw).astype(int)
        labels = [f"{_fmt(float(v[codes == g].min()))}–{_fmt(float(v[codes == g].max()))}" for g in range(used.size)]
        return codes, labels, True
    keys = [_fmt(x) for x in values]
    order = sorted(set(keys), key=lambda s: (s != "False", s))  # False before True, then by text
    index = {k: i for i, k in enumerate(order)}
    return np.array([index[k] for k in keys], dtype=int), order, False


def eta_squared(y: Sequence[float] | np.ndarray, groups: Sequence[int] | np.ndarray) -> tuple[float, float]:
    """(η², adjusted η²) of ``y`` over ``groups``; NaN when y does not vary or n ≤ k."""
    y_a, g_a = np.asarray(y, dtype=float), np.asarray(groups, dtype=int)
    n = y_a.size
    ss_tot = float(np.sum((y_a - y_a.mean()) ** 2)) if n else 0.0
    if n < 2 or ss_tot <= 0.0:
        return math.nan, math.nan
    labels = np.unique(g_a)
    ss_between = sum(float(np.sum(g_a == g)) * (float(y_a[g_a == g].mean()) - float(y_a.mean())) ** 2
                     for g in labels)
    eta2 = min(1.0, ss_between / ss_tot)
    k = labels.size
    adj = max(0.0, 1.0 - (1.0 - eta2) * (n - 1) / (n - k)) if n > k else math.nan
    return eta2, adj


def _scores(rows: list[dict[str, Any]], axes: Sequence[str], y: np.ndarray) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for a in axes:
        codes, _, _ = bins([r[a] for r in rows])
        eta2, adj = eta_squared(y, codes)
        out[a] = {"eta2": eta2, "eta2_adj": adj, "groups": int(np.unique(codes).size)}
    return out


def influence(rows: list[dict[str, Any]], axes: Sequence[str]) -> dict[str, Any]:
    """Every axis's η² for the targets that are defined over ``rows`` (the results table's
    rows, finished cases), the target used and the axes ranked by it (most influential first;
    an axis without a score last).  ``ranked`` is empty when no target varies."""
    done = [r for r in rows if r["exit"] == "completed"]
    res: dict[str, Any] = {"method": METHOD, "target": None, "cases": len(rows), "not_completed": None,
                           "load_rmse_rank": None, "ranked": []}
    if rows and 0 < len(done) < len(rows):
        res["not_completed"] = _scores(rows, axes, np.array([r["exit"] != "completed" for r in rows], dtype=float))
        res["target"] = "not_completed"
    ok = [r for r in done if math.isfinite(r["load_rmse_m"])]
    if len(ok) >= MIN_RANKED:
        rmse = np.array([r["load_rmse_m"] for r in ok])
        rank = np.argsort(np.argsort(rmse, kind="stable"), kind="stable") / (len(ok) - 1)
        res["load_rmse_rank"] = _scores(ok, axes, rank.astype(float))
        res["target"] = res["target"] or "load_rmse_rank"
    if res["target"] is not None:
        sc = res[res["target"]]

        def key(a: str) -> tuple[float, float]:
            s = sc[a]
            adj, eta2 = s["eta2_adj"], s["eta2"]
            return (-(adj if math.isfinite(adj) else -1.0), -(eta2 if math.isfinite(eta2) else -1.0))

        res["ranked"] = sorted(axes, key=key)  # sorted() is stable: ties keep the spec's axis order
    return res
