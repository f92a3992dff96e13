"""Whole-array forms of the online detectors: the same events from a whole sequence at once."""
