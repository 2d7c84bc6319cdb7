"""Needle-insertion force estimation: observer, friction and cutting cores and their nodes."""
