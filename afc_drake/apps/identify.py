"""``afc-identify``: friction identification on the hung robot (Sec. IV-B, Eq. (18))."""

import json
import sys
from pathlib import Path

from afc_drake.apps.common import _common_parser, _load, configure_logging


def identify_main(argv=None) -> int:
    """afc-identify diagrams/identification.yaml [--scenario-text YAML] [--out DIR]

    Runs the Eq. (18) excitation on the hung robot and writes ``friction_fit.json`` (per joint:
    Coulomb + viscous fit, static LuGre fit, the compensator's starting theta),
    ``torque_velocity_map.png`` (Fig. 5d) and, in simulation, ``identification_report.json``
    comparing the fit with the simulated plant's true friction.
    """
    parser = _common_parser("Identify joint friction from motor currents (Sec. IV-B, Eq. (18)).")
    args = parser.parse_args(argv)
    configure_logging()
    scenario = _load(args)
    if scenario.controller.kind != "identification":
        print("error: controller.kind: afc-identify needs 'identification'", file=sys.stderr)
        return 2
    out = Path(args.out or Path("runs") / scenario.name)
    out.mkdir(parents=True, exist_ok=True)
    from afc_drake.analysis.identification_plots import plot_torque_velocity_maps  # noqa: PLC0415
    from afc_drake.control import identification  # noqa: PLC0415
    from afc_drake.controllers.model import make_model_plant  # noqa: PLC0415
    from afc_drake.plant.lugre import LuGreArrays, steady_state_torque  # noqa: PLC0415
    from afc_drake.scenario import joint_friction  # noqa: PLC0415
    from afc_drake.simulation import simulate  # noqa: PLC0415

    log, wall, _, station, _ = simulate(scenario, progress=not args.no_progress)
    if "error" in log:
        print(f"error: the simulation stopped: {log['error']}", file=sys.stderr)
        return 1
    model = make_model_plant(scenario.plant.robot, hung=True)
    fits, maps = identification.identify(
        log, model, station.joint_names, scenario.controller.excitation, station.torque_per_amp_nm
    )
    identification.write_fit(fits, out / "friction_fit.json")
    truth_params = dict(zip(station.joint_names, joint_friction(scenario, station.joint_names)))
    truth = {j: (lambda v, p=LuGreArrays.from_params([truth_params[j]]): steady_state_torque(p, v)) for j in truth_params}
    plot_torque_velocity_maps(maps, fits, out, truth)
    report = {
        f.joint: {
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
    print(f"{'joint':20s} {'Coulomb true':>12s} {'LuGre fit':>10s} {'C+V fit':>8s}  [N m]")
    for j, r in report.items():
        print(f"{j:20s} {r['coulomb_true_nm']:12.2f} {r['coulomb_fit_lugre_nm']:10.2f} {r['coulomb_fit_cv_nm']:8.2f}")
    print(f"wrote {out}/friction_fit.json, torque_velocity_map.png, identification_report.json", file=sys.stderr)
    return 0
