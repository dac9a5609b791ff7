"""Experiments and the report."""
