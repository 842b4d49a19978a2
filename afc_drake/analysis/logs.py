"""The layout of ``log.npz``: one array per logged signal, named with its unit."""


#: Units appended to station port names in log.npz.
STATION_LOG_UNITS = {
    "joint_position": "rad",
    "joint_velocity": "radps",
    "imu_angular_velocity": "radps",
    "imu_linear_acceleration": "mps2",
    "motor_current": "a",
    "ground_truth_state": "",  # [q; v], SI, Drake ordering
    "ground_truth_friction_torque": "nm",
    "ground_truth_bristle_deflection": "rad",
    "ground_truth_applied_torque": "nm",
    "sole_contact_forces": "n",
}


def log_key(port_name: str, unit: str = "") -> str:
    return f"{port_name}_{unit}" if unit and not port_name.endswith(f"_{unit}") else port_name
