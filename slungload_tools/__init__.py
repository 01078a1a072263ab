"""The closed-loop tools, above both the companion and the simulator: the in-process flight
(``sim``), the whole mission through a sim-bridge process (``sitl``), the benchmarks
(``bench``, ``bench_sitl``, ``mocap_timing``) and the plots (``plots``, ``logplot``).
``companion sim|sitl|bench|plot`` load them lazily (``companion.cli_tools``); they need the
``[sim]`` extra (matplotlib)."""
