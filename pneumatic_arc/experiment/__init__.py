"""Scenarios, trajectories, the chamber-A motion, the in-process runner and tuning."""
