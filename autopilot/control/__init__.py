"""One control step with no I/O: the laws applied to telemetry, the accelerations, and the same
over arrays."""
