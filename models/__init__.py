"""Data only: this folder is installed as the package ``afc_drake.model_files`` (robot models,
drive tables, ``package.xml``), found through ``afc_drake.robot.resources.models_dir()``."""
