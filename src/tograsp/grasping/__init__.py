"""Grasp proposal and candidate processing (pipeline stages 5-7)."""
