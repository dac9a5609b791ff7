"""Rerun logs and MP4 videos."""
