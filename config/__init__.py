"""This folder is the package ``gdgaco_mav_config`` once installed (setup.py maps it): the
shipped defaults, vehicle profiles and example scenarios, read through importlib.resources.
Edit the TOML files here; a user file given with ``--config`` overrides ``default.toml``."""
