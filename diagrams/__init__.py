"""Data only: this folder is installed as the package ``afc_drake.scenario_files`` (the shipped
scenarios), found through ``afc_drake.robot.resources`` (``afc-simulate squat``, ``afc-simulate --list``)."""
