"""``afc-sweep``'s grammar: ``--param KEY=SPEC`` and the plan of runs (cases x modes).

``KEY`` is any dotted scenario key, checked against the schema before anything runs. ``SPEC`` is
a grid ``0.5:2.0:7`` (7 values, ends included), a list ``[ekf, ground_truth]``, a fixed value
``4.0``, or a draw ``uniform(-0.1,0.1)`` / ``normal(mean,std)``. A case's random draws and its
``random_seed`` come from ``SeedSequence([--seed, case index])``: the same in every mode and in
every repetition of the sweep.
"""

import itertools
import math
import re
from dataclasses import dataclass

import numpy as np
import yaml

from afc_drake.scenario import Scenario, ScenarioError, check_schema

#: Keys the sweep sets itself (--modes, --seed).
RESERVED_KEYS = {"controller.compensator": "--modes", "random_seed": "--seed"}


# ------------------------------------------------------------------------------------------
# Parameters: KEY=SPEC.


@dataclass(frozen=True)
class ParamSpec:
    """One ``--param KEY=SPEC``: ``kind`` is ``grid`` (``values``), ``fixed`` (``values[0]``),
    ``uniform`` (low ``a``, high ``b``) or ``normal`` (mean ``a``, standard deviation ``b``)."""

    key: str
    kind: str
    values: tuple = ()
    a: float = 0.0
    b: float = 0.0

    @property
    def swept(self) -> bool:
        return self.kind != "fixed"

    @property
    def random(self) -> bool:
        return self.kind in ("uniform", "normal")

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        return float(rng.normal(self.a, self.b))

    def example(self):
        """A value of the parameter's type (for the schema check)."""
        return self.values[0] if self.values else self.a


_DRAW = re.compile(r"^(uniform|normal)\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)$")
_GRID = re.compile(r"^([^:]+):([^:]+):([^:]+)$")


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {text!r} is not finite")
    return value


def nested(key: str, value) -> dict:
    """``("plant.friction_scale", 0.5)`` -> ``{"plant": {"friction_scale": 0.5}}``."""
    for part in reversed(key.split(".")):
        value = {part: value}
    return value


def check_key(key: str, value) -> None:
    """Raises ScenarioError naming ``key`` if it is not a scenario key or ``value`` has the wrong type."""
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"--param {key!r}: expected a dotted scenario key such as plant.friction_scale")
    if key in RESERVED_KEYS:
        raise ScenarioError(f"--param {key}: set by the sweep; use {RESERVED_KEYS[key]}")
    try:
        check_schema(nested(key, value), Scenario)
    except ScenarioError as e:
        raise ScenarioError(f"--param {e}") from None  # the message starts with the key


def parse_param(text: str) -> ParamSpec:
    """Parses ``KEY=SPEC`` and checks the key against the scenario schema (ScenarioError naming it)."""
    key, sep, spec = text.partition("=")
    key, spec = key.strip(), spec.strip()
    if not sep or not spec:
        raise ScenarioError(f"--param {text!r}: expected KEY=SPEC, e.g. plant.friction_scale=0.5:2.0:7")
    where = f"--param {key}"
    if m := _DRAW.match(spec):
        kind, a, b = m.group(1), _number(m.group(2), where), _number(m.group(3), where)
        if kind == "uniform" and not a < b:
            raise ScenarioError(f"{where}: uniform(low, high) needs low < high, got {spec}")
        if kind == "normal" and not b > 0:
            raise ScenarioError(f"{where}: normal(mean, std) needs std > 0, got {spec}")
        param = ParamSpec(key, kind, a=a, b=b)
    elif ":" in spec and not _GRID.match(spec):
        raise ScenarioError(f"{where}: {spec!r} is not a SPEC; a grid is START:STOP:COUNT "
                            f"(e.g. {key}=0.5:2.0:7), a list [a, b], a value, uniform(lo,hi) or normal(mean,std)")
    elif m := _GRID.match(spec):
        start, stop = _number(m.group(1), where), _number(m.group(2), where)
        try:
            count = int(m.group(3))
        except ValueError:
            raise ScenarioError(
                f"{where}: grid START:STOP:COUNT needs an integer COUNT, got {m.group(3)!r}") from None
        if count < 1:
            raise ScenarioError(f"{where}: grid COUNT must be >= 1, got {count}")
        param = ParamSpec(key, "grid", tuple(float(v) for v in np.linspace(start, stop, count)))
    else:
        try:
            value = yaml.safe_load(spec)
        except yaml.YAMLError as e:
            raise ScenarioError(f"{where}: {spec!r} is not a value: {e}") from None
        if isinstance(value, list):
            if not value:
                raise ScenarioError(f"{where}: the list of values is empty")
            param = ParamSpec(key, "grid", tuple(value))
        else:
            param = ParamSpec(key, "fixed", (value,))
    for value in param.values or (param.example(),):
        check_key(key, value)
    return param


# ------------------------------------------------------------------------------------------
# The plan: cases x modes.


@dataclass(frozen=True)
class PlannedRun:
    run_id: str
    case: int
    mode: str
    #: The run's ``random_seed``.
    seed: int
    #: Parameter key -> value (every --param, fixed ones included).
    params: dict

    def row(self) -> dict:
        return {"run_id": self.run_id, "case": self.case, "mode": self.mode, "seed": self.seed, **self.params}

    def override_text(self) -> str:
        """The run's YAML over the scenario: its parameters and its seed."""
        data: dict = {"random_seed": self.seed}
        for key, value in self.params.items():
            _merge(data, nested(key, value))
        return yaml.safe_dump(data, sort_keys=False)


def _merge(into: dict, other: dict) -> None:
    for k, v in other.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def case_seeds(seed: int, case: int) -> tuple[int, np.random.Generator]:
    """The case's ``random_seed`` and the generator of its parameter draws."""
    sequence = np.random.SeedSequence([seed, case])
    return int(sequence.generate_state(1)[0] & 0x7FFFFFFF), np.random.default_rng(sequence)


def plan_runs(params, modes, runs: int = 1, seed: int = 0) -> list[PlannedRun]:
    """Every run of the sweep, in order: grid points x ``runs`` replicates (cases) x modes."""
    if runs < 1:
        raise ValueError(f"--runs must be >= 1, got {runs}")
    keys = [p.key for p in params]
    if len(set(keys)) != len(keys):
        raise ValueError(f"--param: a key is given twice in {keys}")
    grids = [p for p in params if p.kind == "grid"]
    plan = []
    case = 0
    for point in itertools.product(*(p.values for p in grids)):
        grid_values = dict(zip((p.key for p in grids), point))
        for _ in range(runs):
            run_seed, rng = case_seeds(seed, case)
            values = {}
            for p in params:  # draws in --param order: reproducible from the command line
                if p.random:
                    values[p.key] = p.draw(rng)
                elif p.kind == "grid":
                    values[p.key] = grid_values[p.key]
                else:
                    values[p.key] = p.values[0]
            for mode in modes:
                plan.append(PlannedRun(f"c{case:05d}_{mode}", case, mode, run_seed, values))
            case += 1
    return plan
