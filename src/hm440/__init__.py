"""HM440: bond-graph model of the GM Hydramatic 440 powertrain and its 1-2 shift
controller (thesis: "Modelling and Control of an Automatic Transmission").

``hm440.params``, ``hm440.physics`` and ``hm440.integrate`` are standard-library
only: the FMUs carry a copy of them.
"""

__version__ = "0.1.0"
