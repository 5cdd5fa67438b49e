"""Figures and reports (matplotlib)."""
