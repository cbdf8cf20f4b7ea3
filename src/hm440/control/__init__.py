"""Shift control of the HM440 (thesis chapters 3 and 4). Standard library only."""
