"""Largest lateral push the balance controller survives, per wrench distribution.

Standing on the frictionless plant (``plant.friction_scale: 0``) with the ground-truth state, a
0.1 s lateral (+y) force on the pelvis at t = 1 s; the run lasts 2.5 s. For each distribution the
impulse is bisected for two thresholds:

- survived: the robot does not fall (``metrics.fell`` is false),
- feet flat: additionally every sole corner stays in contact the whole run and no sole moves
  more than 1 mm (``min_active_contacts == 8``, ``foot_slip_max_m <= 0.001``).

The bisection assumes the outcome is monotone in the impulse. Survival need not be: with a
soft horizontal CoM a large push can be survived on a rolled sole that a smaller one is not
(docs/results.md), so "largest survived" is the bisection's answer, not
a guarantee for every smaller impulse.

Usage: ``python scripts/push_recovery.py [--max-impulse 40] [--resolution 0.5] [--set YAML]
[--distributions qp]``;
prints a table and writes ``runs/push_recovery.json``. ``--set`` merges YAML over the scenario,
e.g. ``--set "{controller: {centroidal: {cop_region: corners, min_corner_force_n: 25}}}"`` (the
QP keeps every sole corner loaded), with ``kp_com_horizontal_n_per_m: 774, kd_com_horizontal_ns_per_m:
464.4`` added (a soft horizontal CoM, 3 rad/s, that gives way under the push) and
``regularization: 0.01`` (a saturated split that stays off the light sole's limits: the settings
of tests/test_balance_closed_loop.py's push test), or ``--set "{controller: {disturbance_observer: {enabled:
true, time_constant_s: 0.002}}}"`` (the pelvis-wrench estimate in the distribution and the TSID).
"""

import argparse
import json
from pathlib import Path

from afc_drake.analysis import metrics as metrics_mod
from afc_drake.scenario import load_scenario
from afc_drake.simulation import simulate

SQUAT = Path(__file__).resolve().parents[1] / "diagrams" / "squat.yaml"


def push_metrics(impulse_ns: float, distribution: str, extra: str = "") -> dict:
    scenario = load_scenario(
        SQUAT,
        ["{duration: 2.5, plant: {friction_scale: 0.0, pushes: [{start_s: 1.0, duration_s: 0.1, "
         f"impulse_ns: [0.0, {impulse_ns}, 0.0]}}]}}, controller: {{state_source: ground_truth, "
         f"centroidal: {{distribution: {distribution}}}, compensator: none, reference: {{cycles: 0}}}}}}", extra],
    )
    log, wall, _, station, _ = simulate(scenario, progress=False)
    return metrics_mod.compute(scenario, log, wall, station)


def survived(m: dict) -> bool:
    return not m["fell"]


def feet_flat(m: dict) -> bool:
    return survived(m) and m["min_active_contacts"] == 8 and m["foot_slip_max_m"] <= 0.001


def largest(distribution: str, ok, hi: float, resolution: float, cache: dict, extra: str = "") -> float:
    """Bisection for the largest impulse (N s) in [0, hi] with ``ok``; assumes monotonicity."""

    def check(impulse):
        key = (distribution, round(impulse, 6))
        if key not in cache:
            cache[key] = push_metrics(impulse, distribution, extra)
            m = cache[key]
            print(f"  {distribution:13s} {impulse:6.2f} N s: fell={m['fell']} "
                  f"contacts_min={m['min_active_contacts']} slip_max={m['foot_slip_max_m']:.4f} m",
                  flush=True)
        return ok(cache[key])

    lo = 0.0
    if check(hi):
        return hi
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if check(mid) else (lo, mid)
    return lo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-impulse", type=float, default=40.0, help="upper bound, N s")
    parser.add_argument("--resolution", type=float, default=0.5, help="bisection resolution, N s")
    parser.add_argument("--out", default="runs/push_recovery.json")
    parser.add_argument("--set", default="", help="YAML merged over the push scenario")
    parser.add_argument("--distributions", nargs="+", default=["pseudoinverse", "qp"],
                        choices=["pseudoinverse", "qp"], help="which distributions to bisect")
    args = parser.parse_args()
    cache = {}
    result = {}
    for distribution in args.distributions:
        result[distribution] = {
            "largest_survived_impulse_ns": largest(
                distribution, survived, args.max_impulse, args.resolution, cache, args.set
            ),
            "largest_feet_flat_impulse_ns": largest(
                distribution, feet_flat, args.max_impulse, args.resolution, cache, args.set
            ),
        }
    result["resolution_ns"] = args.resolution
    result["set"] = args.set
    print(json.dumps(result, indent=2))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
