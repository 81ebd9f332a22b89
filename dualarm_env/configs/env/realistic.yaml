# The imperfect robot: a realistic set of the sim-to-real knobs, for robustness tests.
# Encoders: a 14-bit absolute encoder resolves 2 pi / 2^14 = 0.38 mrad; noise 0.5 mrad and a
# calibration bias of 1 mrad per joint. One control step (20 ms) of observation delay and of
# command latency. Servo gains within +-10 % and joint damping within +-20 % of nominal. The
# wider payload range of the hard preset, and the bar's friction between 0.5 and 1.0.
joint_noise_std: 5.0e-4          # rad
joint_bias_std: 1.0e-3           # rad
observation_delay: 1             # control steps
action_latency: 1                # control steps
actuator_gain_spread: 0.1
damping_spread: 0.2
object_friction_range: [0.5, 1.0]
object_mass_range: [0.2, 0.8]    # kg
com_offset_range: 0.03           # m
