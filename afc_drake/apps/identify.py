"""``afc-identify``: friction identification on the hung robot (Sec. IV-B, Eq. (18))."""

import json
import sys
from dataclasses import asdict
from pathlib import Path

from afc_drake.apps.common import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    _common_parser,
    _load,
    configure_logging,
    describe_written,
    interrupted,
    output_folder,
)


def identify_main(argv=None) -> int:
    """afc-identify SCENARIO [--scenario-text YAML] [--out DIR] (see :func:`_identify_main`)."""
    try:
        return _identify_main(argv)
    except KeyboardInterrupt:
        return interrupted("afc-identify")


def _identify_main(argv=None) -> int:
    """afc-identify diagrams/identification.yaml [--scenario-text YAML] [--out DIR]

    Runs the Eq. (18) excitation on the hung robot and writes ``friction_fit.json`` (per joint:
    Coulomb + viscous fit, static LuGre fit, the compensator's starting theta),
    ``torque_velocity_map.png`` (Fig. 5d), ``scenario.json``, ``log.npz`` and, in simulation,
    ``identification_report.json`` comparing the fit with the simulated plant's true friction.
    Interrupted by Ctrl-C, it writes ``scenario.json`` and the ``log.npz`` of what was simulated,
    fits nothing, and exits 130.
    """
    parser = _common_parser("Identify joint friction from motor currents (Sec. IV-B, Eq. (18)).")
    args = parser.parse_args(argv)
    configure_logging()
    scenario = _load(args)
    if scenario.controller.kind != "identification":
        print("error: controller.kind: afc-identify needs 'identification', got "
              f"'{scenario.controller.kind}'", file=sys.stderr)
        return EXIT_USAGE
    out = output_folder(args.out or Path("runs") / scenario.name)
    from afc_drake.analysis.identification_plots import plot_torque_velocity_maps  # noqa: PLC0415
    from afc_drake.friction import identification  # noqa: PLC0415
    from afc_drake.kinematics.model_plant import make_model_plant  # noqa: PLC0415
    from afc_drake.plant.config import joint_friction  # noqa: PLC0415
    from afc_drake.plant.lugre import LuGreArrays, steady_state_torque  # noqa: PLC0415
    from afc_drake.simulation import simulate, write_log  # noqa: PLC0415

    log, wall, _, station, _ = simulate(scenario, progress=not args.no_progress)
    (out / "scenario.json").write_text(json.dumps(asdict(scenario), indent=2) + "\n")
    written = [out / "scenario.json", write_log(out / "log.npz", log, station)]
    if not log["complete"]:
        print(f"afc-identify: interrupted at t = {log['sim_end_time_s']:.2f} s of {scenario.duration:.2f} s; "
              f"no fit; {describe_written(out, written)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if "error" in log:
        print(f"error: the simulation stopped: {log['error']}", file=sys.stderr)
        return EXIT_FAILED
    model = make_model_plant(scenario.plant.robot, hung=True)
    fits, maps = identification.identify(
        log, model, station.joint_names, scenario.controller.excitation, station.torque_per_amp_nm
    )
    identification.write_fit(fits, out / "friction_fit.json")
    written.append(out / "friction_fit.json")
    truth_params = dict(zip(station.joint_names, joint_friction(scenario.plant, station.joint_names)))
    truth = {j: (lambda v, p=LuGreArrays.from_params([truth_params[j]]): steady_state_torque(p, v)) for j in truth_params}
    written += plot_torque_velocity_maps(maps, fits, out, truth)
    true_factors = dict(zip(station.joint_names, 1.0 + scenario.plant.actuator.factor_errors(station.joint_names)))
    report = {
        f.joint: {
            "torque_factor_true": float(true_factors[f.joint]),
            "torque_factor_fit": f.torque_factor,
            "torque_factor_fit_std": f.torque_factor_std,
            "coulomb_true_nm": truth_params[f.joint].coulomb_nm,
            "coulomb_fit_lugre_nm": f.lugre_coulomb_nm,
            "coulomb_fit_cv_nm": f.coulomb_nm,
            "coulomb_rel_error_lugre": f.lugre_coulomb_nm / truth_params[f.joint].coulomb_nm - 1.0,
            "coulomb_rel_error_cv": f.coulomb_nm / truth_params[f.joint].coulomb_nm - 1.0,
            "stiction_true_nm": truth_params[f.joint].stiction_nm,
            "stiction_fit_nm": f.lugre_stiction_nm,
            "viscous_true_nms_per_rad": truth_params[f.joint].viscous_nms_per_rad,
            "viscous_fit_nms_per_rad": f.lugre_viscous_nms_per_rad,
        }
        for f in fits
    }
    (out / "identification_report.json").write_text(json.dumps(
        {"note": "simulation only: the plant's true LuGre parameters, for checking the fit",
         "wall_time_s": wall, "joints": report}, indent=2) + "\n")
    written.append(out / "identification_report.json")
    print(f"{'joint':20s} {'Coulomb true':>12s} {'LuGre fit':>10s} {'C+V fit':>8s}  [N m]   "
          f"{'factor true':>11s} {'fit':>6s}")
    for j, r in report.items():
        print(f"{j:20s} {r['coulomb_true_nm']:12.2f} {r['coulomb_fit_lugre_nm']:10.2f} {r['coulomb_fit_cv_nm']:8.2f}"
              f"         {r['torque_factor_true']:11.3f} {r['torque_factor_fit']:6.3f}")
    print(describe_written(out, written), file=sys.stderr)
    return 0
