# DualArmCarryHard-v0: the wider task distribution. Load with gymnasium.make("DualArmCarryHard-v0"),
# or gymnasium.make("DualArmCarry-v0", config="hard").
#
# Distribution: task "hard", the bar's start and goal centres uniform (over a table of 2048 holdable
# poses) in a box of +-(8, 10, 8) cm around (0.38, 0, 0.32) m (default +-(4, 5, 4) cm), tilted by up
# to 25 deg about a uniform axis (default 10 deg); payload mass uniform in [0.2, 0.8] kg (default
# [0.3, 0.5]), centre-of-mass offset uniform in +-3 cm per axis (default +-2 cm). Everything else is
# the default's: grip limits 30 N and 3 N m, speed limits 0.15 m/s, 0.5 rad/s, 1.0 rad/s per joint.
task: hard
object_mass_range: [0.2, 0.8]
com_offset_range: 0.03
