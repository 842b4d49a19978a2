"""Data only: this folder is installed as the package ``afc_drake.scenario_files`` (the shipped
scenarios), found through ``afc_drake.resources`` (``afc-simulate squat``, ``afc-simulate --list``)."""
