"""Whole jobs made of stages: bench run, bench simulate, bench sweep."""
