"""Physical constants every block shares (one definition each)."""

import numpy as np

#: Standard gravity's magnitude, m/s^2: the plant's, the IMU's and every controller model's.
GRAVITY_MPS2 = 9.81

#: Gravity in the world frame (z up), m/s^2.
GRAVITY_W = np.array([0.0, 0.0, -GRAVITY_MPS2])
