"""Knives from their bounding box."""
