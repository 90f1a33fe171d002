"""What is computed from saved states: the metric formulas (metrics), one run's metrics
(run_metrics) and the paper's figures (figures). Definitions in docs/metrics.md."""
