"""The model of eqs. (1)-(4): parameters, closed forms, the exact hybrid plant and its
simulation, the encoder, and trajectories sampled as a controller does."""
