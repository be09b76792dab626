"""Pure control algorithms (no I/O, no clocks, no shared memory): estimator, planners, whole-body control."""
