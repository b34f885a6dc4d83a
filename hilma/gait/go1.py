"""Go1 leg ordering, gait offsets and leg geometry constants shared by the gait modules."""

import numpy as np

LEG_NAMES = ("FL", "FR", "RL", "RR")
NUM_LEGS = 4
NUM_JOINTS = 12
JOINT_NAMES = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in ("hip", "thigh", "calf"))

# Trot: diagonal pairs swing together; FL+RR at offset 0, FR+RL at offset pi.
TROT_PHASE_OFFSETS = np.array([0.0, np.pi, np.pi, 0.0])
# Diagonal pairs as leg indices: pair 0 = (FL, RR), pair 1 = (FR, RL).
DIAGONAL_PAIRS = ((0, 3), (1, 2))
# Pair index of each leg (FL, FR, RL, RR).
LEG_PAIR = np.array([0, 1, 1, 0])

# +1 for left legs, -1 for right legs.
LEG_SIDE = np.array([1.0, -1.0, 1.0, -1.0])

# Hip (abduction joint) xy positions in the base frame, metres; hips lie at z = 0.
HIP_XY = np.array(
    [
        [+0.1881, +0.04675],
        [+0.1881, -0.04675],
        [-0.1881, +0.04675],
        [-0.1881, -0.04675],
    ]
)
HIP_POS = np.concatenate([HIP_XY, np.zeros((NUM_LEGS, 1))], axis=1)

L1 = 0.08  # abduction offset (thigh frame along +y for left legs, -y for right)
L2 = 0.213  # thigh length
L3 = 0.213  # calf length

# Neutral foot xy in the footprint frame: directly below the thigh joint.
NEUTRAL_FOOT_XY = HIP_XY + np.stack([np.zeros(NUM_LEGS), LEG_SIDE * L1], axis=1)
