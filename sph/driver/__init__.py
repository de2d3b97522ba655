"""The driver layer: the run loop with its watchdog and checkpoints, outputs and reports; the one
place that names both engines (``engines.make_engine``)."""
