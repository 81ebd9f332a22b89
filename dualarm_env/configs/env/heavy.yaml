# DualArmCarryHeavy-v0 ("heavy or fragile"): a payload near the model's limit held by a weak grasp,
# on a robot allowed to move twice as fast, so that how fast the bar is carried decides whether the
# grasp holds. Load with gymnasium.make("DualArmCarryHeavy-v0"), or
# gymnasium.make("DualArmCarry-v0", config="heavy").
#
# Distribution: the default task's workspace (task "default": bar centre within +-(4, 5, 4) cm of
# (0.38, 0, 0.32) m, tilt up to 10 deg); payload mass uniform in [0.9, 1.0] kg (the top of the
# supported 0.01-1.0 kg, params.PAYLOAD_MASS_LIMITS), centre-of-mass offset uniform in +-1 cm per
# axis. A hand's grasp breaks above 7.2 N or 1.15 N m (default 30 N, 3 N m): the bar's weight alone
# loads each hand with about 4.4-4.9 N and 0.4-0.9 N m at rest (and up to 7.0 N, 1.07 N m while the
# arms settle at reset), so the margin left for the motion is small. Speed limits twice the
# default's (0.3 m/s and 1.0 rad/s for the bar in "object" mode, 2.0 rad/s per joint) let a policy
# move fast enough to break it; the scripted planners' default durations follow these limits.
# Grasp force and torque magnitudes are observed (obs[OBS["grasp_force"]], obs[OBS["grasp_torque"]]).
#
# Why these values (docs/details.md, "Task suite"): with the default speed limits a plan's speed
# changes the peak grasp wrench by at most about 0.5 N / 0.2 N m, less than the spread of the static
# load across episodes, so no grip limit separates fast plans from slow ones. With these values,
# on 100 tuning seeds (2000000+, limits off, break = peak above a limit): cartesian@x1.5 breaks 2 %,
# cartesian 10 %, cartesian@x0.6 31 %.
task: default
object_mass_range: [0.9, 1.0]    # kg
com_offset_range: 0.01           # m
grip_force_limit: 7.2            # N
grip_torque_limit: 1.15          # N m
max_object_speed: 0.3            # m/s at action 1, "object" mode
max_object_angular_speed: 1.0    # rad/s at action 1, "object" mode
max_joint_speed: 2.0             # rad/s at action 1
