"""Console entry points (see pyproject.toml): ``afc-simulate``."""

import argparse
import json
import logging
import shutil
import subprocess
import sys
from pathlib import Path

from afc_drake.scenario import ScenarioError, load_scenario


def configure_logging() -> None:
    """The console programs' logging: warnings and errors, plus the one-time note of how long
    the compiled kernels took (`afc_drake.jit`, first run on a machine)."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("afc_drake.jit").setLevel(logging.INFO)


def _common_parser(description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("scenario", help="scenario YAML file (diagrams/*.yaml)")
    parser.add_argument("--scenario-text", action="append", default=[],
                        help="YAML merged over the file, e.g. 'duration: 2.0' (repeatable; later ones win)")
    parser.add_argument("--out", default=None, help="output folder (default: runs/<scenario name>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _load(args):
    try:
        return load_scenario(args.scenario, args.scenario_text)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def simulate_main(argv=None) -> int:
    """afc-simulate SCENARIO.yaml [--scenario-text YAML] [--out DIR] [--meshcat]"""
    parser = _common_parser("Simulate one scenario; writes metrics.json, log.npz and plots.")
    parser.add_argument("--meshcat", action="store_true", help="show the robot live in Meshcat and save replay.html "
                        "(always on for the humanoid)")
    parser.add_argument("--no-meshcat", action="store_true", help="no Meshcat and no replay.html, even for the humanoid")
    args = parser.parse_args(argv)
    configure_logging()
    scenario = _load(args)
    out = Path(args.out or Path("runs") / scenario.name)
    meshcat = None
    if (args.meshcat or scenario.plant.robot == "humanoid") and not args.no_meshcat:
        from pydrake.geometry import StartMeshcat  # noqa: PLC0415

        meshcat = StartMeshcat()
    from afc_drake.simulate import run  # noqa: PLC0415

    metrics = run(scenario, out, meshcat=meshcat, progress=not args.no_progress)
    if shutil.which("dot"):
        subprocess.run(["dot", "-Tsvg", str(out / "diagram.dot"), "-o", str(out / "diagram.svg")], check=False)
    print(json.dumps(metrics, indent=2))
    print(f"wrote {out}/metrics.json, log.npz and plots", file=sys.stderr)
    return 0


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
    from afc_drake import identification  # noqa: PLC0415
    from afc_drake.controllers import make_model_plant  # noqa: PLC0415
    from afc_drake.identification_plots import plot_torque_velocity_maps  # noqa: PLC0415
    from afc_drake.lugre import LuGreArrays, steady_state_torque  # noqa: PLC0415
    from afc_drake.scenario import joint_friction  # noqa: PLC0415
    from afc_drake.simulate import simulate  # noqa: PLC0415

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
