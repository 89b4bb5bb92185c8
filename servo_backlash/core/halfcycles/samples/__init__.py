"""Extrema and stops from samples alone: noise estimates, the sample guard, the detector
for noisy readings and the fit of each extremum."""
