"""The files that ship with the package: robot models and scenarios.

``models/`` (URDFs, drive tables, ``package.xml``) and ``diagrams/`` (scenario YAML) stay at the
top of the repository and are installed inside the package as ``afc_drake.model_files`` and
``afc_drake.scenario_files`` (see ``pyproject.toml``). They are found here through
:mod:`importlib.resources`, so a wheel install and an editable install (``pip install -e .``)
resolve them alike, and nothing depends on the working directory.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

MODEL_FILES = "afc_drake.model_files"
SCENARIO_FILES = "afc_drake.scenario_files"


class ResourceError(ValueError):
    """A shipped file that is not there (the message names what was asked for)."""


def _folder(package: str) -> Path:
    folder = resources.files(package)
    # Installed packages are plain folders on disk (never zipped): Drake's parser needs real paths.
    path = Path(str(folder))
    if not path.is_dir():
        raise ResourceError(f"{package}: the package's data folder is missing ({path}); reinstall afc_drake")
    return path


def models_dir() -> Path:
    """The folder of the robot models (``package.xml`` of ``package://afc_drake_models``)."""
    return _folder(MODEL_FILES)


def scenarios_dir() -> Path:
    """The folder of the shipped scenarios (the repository's ``diagrams/``)."""
    return _folder(SCENARIO_FILES)


def scenario_names() -> list[str]:
    """Names of the shipped scenarios (file stems), sorted: ``squat``, ``manipulator_3dof``, ..."""
    return sorted(p.stem for p in scenarios_dir().glob("*.yaml"))


def scenario_path(name_or_path) -> Path:
    """A scenario file: ``name_or_path`` itself if it is an existing file or ends in .yaml/.yml,
    else the shipped scenario of that name (``squat`` -> ``diagrams/squat.yaml``).

    Raises ResourceError naming the scenario and the shipped names when neither exists.
    """
    text = str(name_or_path)
    path = Path(text)
    if path.is_file() or path.suffix in (".yaml", ".yml") or "/" in text:
        if not path.exists():
            raise ResourceError(f"scenario file {text} does not exist")
        return path
    shipped = scenarios_dir() / f"{text}.yaml"
    if shipped.is_file():
        return shipped
    raise ResourceError(f"scenario '{text}' is neither a file nor a shipped scenario; "
                        f"shipped: {', '.join(scenario_names())}")
