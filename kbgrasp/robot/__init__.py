"""The arm + hand model."""
