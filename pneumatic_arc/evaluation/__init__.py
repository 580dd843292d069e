"""Offline evaluation: the metrics of DESIGN.md from time series (numpy arrays, never messages)."""
