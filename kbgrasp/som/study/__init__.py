"""The paper's 2-D simulation study (Figs. 4, 5)."""
