"""Trajectories: quintic time scaling (jtraj), pose interpolation, splines and the paper's joint-file driver."""
