# The target domain of RLPD, standing in for the paper's real robot (Sec. VI-A3 names its gaps: a load that
# is not a cube, high localization noise near the load, other friction and stiffness). The gazebo-like
# physics and protocol with 24 attempts (6 per goal), and on top of it:
# [choice] a long, narrow load (36 x 20 x 16 cm, 2.5 kg) that slides on the floor (friction 0.35 for the
# load-floor contact alone; the robot's feet keep the floor's 0.8), so it slides on after a push and turns where a
# cube would not; UWB-like noise about twice the gazebo-like suite's near the load. Sized so the zero-shot base is well short of the goal at 0.3 m (BENCHMARKS.md,
# "The real-like target domain").
extends: gazebo-like-24.yaml
name: real-like
load_size_m: [0.36, 0.2, 0.16]
load_mass_kg: 2.5
load_floor_friction: 0.35
position_noise: {far_std_m: 0.03, near_std_m: 0.15, near_radius_m: 0.8}
seed: 4242
