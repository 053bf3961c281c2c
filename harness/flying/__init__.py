"""Flying: controller SPECs and their processes, one flight and a pair, watchdog, executors, warm pool."""
