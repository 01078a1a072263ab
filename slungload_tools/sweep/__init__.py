"""``companion sweep``: many ``companion sim`` flights over config axes (issue #12, DESIGN.md §9).

spec (TOML spec → cases), engine (local processes, one per case, with a deadline), results
(one Parquet part per finished case, merged into ``results.parquet``), cli (the command)."""
