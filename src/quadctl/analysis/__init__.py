"""Metrics of runs and the paper's claims as checks."""
