"""The layout of ``log.npz``, and :func:`load_log` to read it by name.

A run's log holds one array per logged signal, ``(samples, columns)``, sampled every
``logging.period_s``, all on the time base ``time_s``. Each key ends with the unit of its columns
(``joint_position_rad``, ``sole_contact_forces_n``); a key whose columns have different units
ends with ``_si`` (each column in SI, its own unit listed). Beside each signal ``KEY`` the file
holds ``KEY__columns`` (the column names) and ``KEY__units`` (one unit per column), so a script
can read a column by name without knowing the order::

    from afc_drake.analysis.logs import load_log
    log = load_log("runs/squat/log.npz")
    knee = log.column("joint_position_rad", "<a joint name>")        # rad, one per sample
    z = log.column("ground_truth_state_si", "<base body>_z")         # m (Drake's state names)
    log.units("controller_theta_hat_si")[:2]                         # ['N m', 'N m']

``docs/architecture.md`` lists every key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Units appended to station port names in log.npz.
STATION_LOG_UNITS = {
    "joint_position": "rad",
    "joint_velocity": "radps",
    "imu_angular_velocity": "radps",
    "imu_linear_acceleration": "mps2",
    "motor_current": "a",
    "ground_truth_state": "si",  # [q; v], Drake ordering
    "ground_truth_friction_torque": "nm",
    "ground_truth_bristle_deflection": "rad",
    "ground_truth_applied_torque": "nm",
    "sole_contact_forces": "n",
    # The LCM station's own signals (the controller's log over LCM, afc_drake.lcm.bridge):
    "command_current": "a",  # the currents sent to the robot
    "status_sequence": "count",  # of the status the tick used
    "status_utime": "us",  # the robot's clock of that status
}

#: Units appended to the controller's output port names (``controller_<port>_<unit>``) where the
#: port name does not end with its unit already.
CONTROLLER_LOG_UNITS = {
    "theta_hat": "si",
    "u": "unitless",
    "com_reference": "si",
    "state_estimate": "si",
    "task_error": "si",
    "sliding_sigma": "si",
    "constraint_status": "si",
    "desired_wrenches": "si",
    "estimated_pelvis_wrench": "si",
    "estimated_contact_wrenches": "si",
    "ekf_covariance_diagonal": "si",
    "model_upper_body_parameters": "si",
    "model_torque_factors": "unitless",
    "model_friction_parameters": "si",
    "model_parameter_std": "si",
    "walking_contact_schedule": "unitless",
    "walking_planned_contact_schedule": "unitless",
    "walking_early_touchdown": "unitless",
    "walking_late_touchdown": "unitless",
    "walking_released": "unitless",
    "walking_swing_foot_reference": "si",
    "walking_swing_foot_index": "unitless",
    "walking_dcm_reference": "m",
    "walking_cop_reference": "m",
}

#: The unit a key's suffix names, as printed in ``KEY__units``.
SUFFIX_UNITS = {
    "rad": "rad", "radps": "rad/s", "mps2": "m/s^2", "mps": "m/s", "m": "m", "a": "A",
    "nm": "N m", "n": "N", "s": "s", "count": "1", "unitless": "1", "us": "us",
}

#: Key suffix separating a log signal's array from its metadata.
COLUMNS_SUFFIX, UNITS_SUFFIX = "__columns", "__units"

XYZ = ("x", "y", "z")


def log_key(port_name: str, unit: str = "") -> str:
    """``port_name`` with ``_unit`` appended, unless it already ends with it."""
    return f"{port_name}_{unit}" if unit and not port_name.endswith(f"_{unit}") else port_name


def controller_log_key(port_name: str) -> str:
    """The log key of a controller output: ``joint_torque`` is ``commanded_torque_nm``, every
    other port ``controller_<port>[_<unit>]``."""
    if port_name == "joint_torque":
        return "commanded_torque_nm"
    return "controller_" + log_key(port_name, CONTROLLER_LOG_UNITS.get(port_name, ""))


def _state_units(names) -> list[str]:
    """Units of Drake's state names (``<base>_qw``, ``<base>_x``, ``*_joint_q``, ``<base>_wx``,
    ``<base>_vx``, ``*_joint_w``)."""
    units = []
    for name in names:
        tail = name.rsplit("_", 1)[-1]
        if tail in ("qw", "qx", "qy", "qz"):
            units.append("1")
        elif tail in XYZ:
            units.append("m")
        elif tail == "q":
            units.append("rad")
        elif tail in ("wx", "wy", "wz", "w"):
            units.append("rad/s")
        elif tail in ("vx", "vy", "vz"):
            units.append("m/s")
        else:
            raise ValueError(f"log layout: no unit known for the state element '{name}'")
    return units


def _wrench_columns(prefixes):
    names = [f"{p}_{c}" for p in prefixes for c in ("fx", "fy", "fz", "nx", "ny", "nz")]
    return names, ["N", "N", "N", "N m", "N m", "N m"] * len(prefixes)


def column_layout(key: str, width: int, *, joint_names, state_names, error_state_names=()):
    """(column names, units) of the log signal ``key`` with ``width`` columns.

    ``joint_names``: the actuated joints in the controller's order; ``state_names``: the plant's
    ``[q; v]`` element names (``MultibodyPlant.GetStateNames(False)``); ``error_state_names``: the
    EKF's error-state names. Raises ValueError for a key this layout does not know (a test runs
    every shipped scenario's log through it).
    """
    joints = list(joint_names)
    n = len(joints)
    unit = SUFFIX_UNITS.get(key.rsplit("_", 1)[-1])
    if key in ("ground_truth_state_si", "controller_state_estimate_si"):
        names = list(state_names)
        return names, _state_units(names)
    if key == "sole_contact_forces_n":
        return ([f"{s}_{c}" for s in ("left_sole", "right_sole") for c in ("fx", "fy", "fz")] + ["active_contacts"],
                ["N"] * 6 + ["1"])
    if key in ("controller_theta_hat_si", "controller_model_friction_parameters_si"):
        return ([f"theta_c_{j}" for j in joints] + [f"theta_s_{j}" for j in joints],
                ["N m"] * n + ["N m s/rad"] * n)
    if key == "controller_model_upper_body_parameters_si":
        return ["mass"] + [f"com_{c}" for c in XYZ], ["kg", "m", "m", "m"]
    if key == "controller_model_parameter_std_si":  # afc_drake.adaptation.model_adaptation.ParameterLayout
        return (["mass", "first_moment_x", "first_moment_y", "first_moment_z"] + [f"kappa_{j}" for j in joints]
                + [f"theta_c_{j}" for j in joints] + [f"theta_s_{j}" for j in joints],
                ["kg"] + ["kg m"] * 3 + ["1"] * n + ["N m"] * n + ["N m s/rad"] * n)
    if key == "controller_com_reference_si":
        return ([f"com_{c}" for c in XYZ] + [f"com_v{c}" for c in XYZ] + [f"com_a{c}" for c in XYZ],
                ["m"] * 3 + ["m/s"] * 3 + ["m/s^2"] * 3)
    if key == "controller_task_error_si":  # e^d of Eq. (6): a wrench about the CoM
        return [f"e_{c}" for c in ("fx", "fy", "fz", "nx", "ny", "nz")], ["N"] * 3 + ["N m"] * 3
    if key == "controller_sliding_sigma_si":  # Eq. (13): CoM rows, then orientation rows
        return [f"sigma_com_{c}" for c in XYZ] + [f"sigma_orientation_{c}" for c in XYZ], ["m/s"] * 3 + ["rad/s"] * 3
    if key == "controller_constraint_status_si":
        return ["unilateral_margin", "friction_margin", "cop_margin"], ["N", "N", "N m"]
    if key in ("controller_desired_wrenches_si", "controller_estimated_contact_wrenches_si"):
        return _wrench_columns(("left_sole", "right_sole"))
    if key == "controller_estimated_pelvis_wrench_si":
        return _wrench_columns(("pelvis",))
    if key == "controller_ekf_covariance_diagonal_si":
        squared = {"p": "m^2", "v": "(m/s)^2", "theta": "rad^2", "b_a": "(m/s^2)^2", "b_g": "(rad/s)^2"}
        names = list(error_state_names)
        return [f"var_{e}" for e in names], [squared[e.rsplit("_", 1)[0].replace("_left", "").replace("_right", "")] for e in names]
    if key == "controller_walking_early_touchdown_unitless":  # afc_drake.locomotion.contact_schedule
        return ["left_sole_early_touchdown", "right_sole_early_touchdown"], ["1", "1"]
    if key == "controller_walking_late_touchdown_unitless":  # held swinging past the plan, (C2)
        return ["left_sole_held", "right_sole_held"], ["1", "1"]
    if key == "controller_walking_released_unitless":  # moved while scheduled down, (C3)
        return ["left_sole_released", "right_sole_released"], ["1", "1"]
    if key in ("controller_walking_contact_schedule_unitless",  # each sole's load share
               "controller_walking_planned_contact_schedule_unitless"):
        return ["left_sole_load_share", "right_sole_load_share"], ["1", "1"]
    if key == "controller_walking_swing_foot_index_unitless":
        return ["swing_foot_index"], ["1"]
    if key in ("controller_walking_dcm_reference_m", "controller_walking_cop_reference_m"):
        return ["x", "y"], ["m", "m"]
    if key == "controller_walking_swing_foot_reference_si":  # afc_drake.locomotion.swing_foot
        return ([f"p_{c}" for c in XYZ] + [f"v_{c}" for c in XYZ] + [f"a_{c}" for c in XYZ]
                + ["yaw", "yaw_rate", "yaw_acceleration"],
                ["m"] * 3 + ["m/s"] * 3 + ["m/s^2"] * 3 + ["rad", "rad/s", "rad/s^2"])
    if key == "controller_ekf_rejected_sample_count":
        return ["rejected_samples"], ["1"]
    if key == "controller_ekf_sole_outlier_count":  # (E8)
        return ["sole_outliers"], ["1"]
    if key == "controller_recovery_step_count":  # afc_drake.locomotion.recovery_steps
        return ["recovery_steps_started"], ["1"]
    if key in ("status_sequence_count", "status_utime_us"):  # the LCM station's
        return [key.rsplit("_", 1)[0]], [unit]
    if unit is not None and width == 3 and key.startswith(("imu_", "controller_com_", "controller_ee_")):
        return list(XYZ), [unit] * 3
    if unit is not None and width == n:
        return joints, [unit] * n
    raise ValueError(f"log layout: no column layout for '{key}' ({width} columns)")


class RunLog:
    """A loaded ``log.npz``: ``log[key]`` is the array, ``log.columns(key)`` / ``log.units(key)``
    name its columns, ``log.column(key, name)`` is one column."""

    def __init__(self, arrays: dict, columns: dict, units: dict):
        self._arrays, self._columns, self._units = arrays, columns, units

    def __getitem__(self, key):
        try:
            return self._arrays[key]
        except KeyError:
            raise KeyError(f"log has no signal '{key}'; it has {sorted(self._arrays)}") from None

    def __contains__(self, key):
        return key in self._arrays

    def __iter__(self):
        return iter(self._arrays)

    def keys(self):
        return self._arrays.keys()

    def items(self):
        return self._arrays.items()

    def get(self, key, default=None):
        return self._arrays.get(key, default)

    def columns(self, key) -> list[str]:
        self[key]
        return list(self._columns.get(key, ()))

    def units(self, key) -> list[str]:
        self[key]
        return list(self._units.get(key, ()))

    def column(self, key, name) -> np.ndarray:
        names = self.columns(key)
        if name not in names:
            raise KeyError(f"log signal '{key}' has no column '{name}'; columns: {names}")
        return self[key][:, names.index(name)]


def save_log(path, log: dict, *, joint_names, state_names, error_state_names=(), extra_layouts=None) -> Path:
    """Writes ``log`` (key -> array; ``None`` values are left out) with its column names and units.

    ``extra_layouts``: key -> (names, units) for signals :func:`column_layout` does not know
    (the LCM robot's ``robot_interface_si``)."""
    extra_layouts = extra_layouts or {}
    arrays = {k: np.asarray(v) for k, v in log.items() if v is not None}
    meta = {}
    for key, data in arrays.items():
        if key == "time_s":
            names, units = ["time"], ["s"]
        elif data.ndim != 2:
            continue  # scalars and strings: sim_end_time_s, error, complete
        elif key in extra_layouts:
            names, units = extra_layouts[key]
        else:
            names, units = column_layout(key, data.shape[1], joint_names=joint_names,
                                         state_names=state_names, error_state_names=error_state_names)
            if len(names) != data.shape[1]:
                raise ValueError(f"log layout: '{key}' has {data.shape[1]} columns, its layout {len(names)}")
        meta[key + COLUMNS_SUFFIX] = np.array(names)
        meta[key + UNITS_SUFFIX] = np.array(units)
    path = Path(path)
    np.savez_compressed(path, **arrays, **meta)
    return path


def load_log(path) -> RunLog:
    """Reads a run's ``log.npz`` (see the module docstring)."""
    arrays, columns, units = {}, {}, {}
    with np.load(path, allow_pickle=False) as data:
        for key in data.files:
            if key.endswith(COLUMNS_SUFFIX):
                columns[key[: -len(COLUMNS_SUFFIX)]] = [str(s) for s in data[key]]
            elif key.endswith(UNITS_SUFFIX):
                units[key[: -len(UNITS_SUFFIX)]] = [str(s) for s in data[key]]
            else:
                arrays[key] = data[key]
    return RunLog(arrays, columns, units)
