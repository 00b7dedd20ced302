"""Perception stages: object candidates, part candidates, marks overlays."""
