"""Scenarios, the closed-loop runner and its metrics (§IV-F, §V)."""
