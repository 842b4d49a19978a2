"""Shared fixtures. Tests run from the repository root (paths like diagrams/squat.yaml)."""

import json
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
os.chdir(REPO)

#: The identification run shared by the tests that need an identified friction fit: all 12 leg
#: joints, 6 s each (afc-identify, Eq. (18)).
IDENTIFICATION_TEXT = "duration: 72.0\ncontroller: {excitation: {seconds_per_joint: 6.0}}"


@pytest.fixture(scope="session")
def identified_friction(tmp_path_factory):
    """(output folder, identification_report joints) of one afc-identify run."""
    from afc_drake.apps.identify import identify_main  # noqa: PLC0415

    out = tmp_path_factory.mktemp("identification")
    code = identify_main(["diagrams/identification.yaml", "--out", str(out), "--no-progress",
                          "--scenario-text", IDENTIFICATION_TEXT])
    assert code == 0
    report = json.loads((out / "identification_report.json").read_text())["joints"]
    return out, report
