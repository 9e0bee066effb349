"""Grasp success in simulation: paired tabletop trials of scorers, and their statistics."""
