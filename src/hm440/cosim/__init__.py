"""SSP system description and the fmpy co-simulation master."""
