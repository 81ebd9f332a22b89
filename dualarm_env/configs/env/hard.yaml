# The wider task distribution: start and goal boxes of +-8/10/8 cm and tilts up to 25 deg.
task: hard
object_mass_range: [0.2, 0.8]
com_offset_range: 0.03
