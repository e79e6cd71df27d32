"""The robot files nsmc ships: installed as the data package ``nsmc.urdf`` (pyproject.toml)."""
