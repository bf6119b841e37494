"""Tracking controllers of section III: feedback linearization, adaptive, fuzzy-gain adaptive."""
