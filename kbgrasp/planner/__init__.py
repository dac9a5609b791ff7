"""Codebook build, eq-13 selection, replay with updates, baselines."""
