"""The few figures of a run a person reads first, as a table (``metrics.json`` has them all)."""

#: (metrics key, label, scale, shown unit). Rows whose value is missing or null are left out.
SUMMARY_ROWS = (
    ("complete", "complete", None, ""),
    ("sim_time_s", "simulated", 1.0, "s"),
    ("wall_time_s", "wall time", 1.0, "s"),
    ("realtime_factor", "real-time factor", 1.0, "x"),
    ("fell", "fell", None, ""),
    ("com_z_rmse_m", "CoM z RMSE", 1e3, "mm"),
    ("com_z_displacement_rmse_m", "CoM z displacement RMSE", 1e3, "mm"),
    ("com_rmse_m", "CoM RMSE", 1e3, "mm"),
    ("com_z_max_abs_error_m", "CoM z max abs error", 1e3, "mm"),
    ("base_tilt_max_rad", "base tilt max", 1e3, "mrad"),
    ("min_foot_normal_force_n", "min sole normal force", 1.0, "N"),
    ("foot_slip_max_m", "foot slip max", 1e3, "mm"),
    ("ekf_position_rmse_m", "EKF position RMSE", 1e3, "mm"),
    ("ekf_velocity_rmse_mps", "EKF velocity RMSE", 1e3, "mm/s"),
    ("ekf_tilt_rmse_rad", "EKF tilt RMSE", 1e3, "mrad"),
    ("z_rmse_m", "end effector z RMSE", 1e3, "mm"),
    ("torque_total_variation_nm_per_s", "torque total variation", 1.0, "N m/s"),
    ("controller_tick_p50_ms", "controller tick p50", 1.0, "ms"),
    ("controller_tick_p99_ms", "controller tick p99", 1.0, "ms"),
)


def format_value(value, scale) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if scale is None:
        return str(value)
    x = value * scale
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


def summary_table(metrics: dict, *, baseline: dict | None = None, baseline_label: str = "baseline") -> str:
    """A Markdown table of ``SUMMARY_ROWS`` for ``metrics`` (and a ``baseline`` column)."""
    runs = [metrics] + ([baseline] if baseline else [])
    header = ["", "unit", metrics.get("scenario", "run")] + ([baseline_label] if baseline else [])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key, label, scale, unit in SUMMARY_ROWS:
        values = [run.get(key) for run in runs]
        if all(v is None for v in values):
            continue
        cells = [label, unit] + ["" if v is None else format_value(v, scale) for v in values]
        lines.append("| " + " | ".join(cells) + " |")
    if metrics.get("error"):
        lines.append(f"\nthe simulation stopped on an error: {metrics['error']}")
    return "\n".join(lines) + "\n"
