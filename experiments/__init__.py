"""The experiment files nsmc ships: installed as the data package ``nsmc.experiments`` (pyproject.toml);
``nsmc run NAME`` runs one by its file stem."""
