"""Figures and the end-to-end reproduction report."""
