"""The robot: the paper's D-H tables and kinematics, the MJCF model generated from them."""
