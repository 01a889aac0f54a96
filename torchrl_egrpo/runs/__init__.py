"""Run bookkeeping: checkpoints, run identity, metrics, loggers."""
