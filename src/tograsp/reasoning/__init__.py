"""Reasoning stages: instruction parsing, object and part selection, the structured critic."""
