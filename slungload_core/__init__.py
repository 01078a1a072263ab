"""The shared core of the companion and the simulator: frames and their conversions
(``frames``), geometry on S² and SO(3) (``geometry``), the PoseStamped wire format (``cdr``),
and the configuration schema and loader (``config``).  It imports neither ``companion`` nor
``sim_bridge``; both build on it (see the README's layout section)."""
