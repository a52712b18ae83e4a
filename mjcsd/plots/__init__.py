"""Plots: the paper's figures, one module per study (matplotlib, Agg backend)."""
