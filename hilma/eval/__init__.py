"""Evaluation: suites, metrics, reports (tables, plots, videos), benchmarks."""
