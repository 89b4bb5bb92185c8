"""Identification of K, T_m, C and α from recorded angles, and validation on another
record."""
