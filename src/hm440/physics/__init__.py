"""Physics of the HM440 powertrain (thesis chapter 2). Standard library only."""
