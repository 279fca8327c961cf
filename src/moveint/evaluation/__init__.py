"""Evaluation: the Table II measure, run evaluation, seeds, baselines compared, cross-validation."""
