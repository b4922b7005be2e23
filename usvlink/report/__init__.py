"""Figures of a run directory, like the paper's Figs. 3-6."""
