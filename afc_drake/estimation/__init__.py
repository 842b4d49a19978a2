"""State estimation: the floating-base EKF, the momentum (disturbance) observer."""
