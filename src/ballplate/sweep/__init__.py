"""``ballplate sweep``: Monte-Carlo and grid sweeps of the closed loop over parameters and gains."""
