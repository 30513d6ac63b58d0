"""Evaluation: the test-set protocol, the baselines (policies), and the reports (pure writers)."""
