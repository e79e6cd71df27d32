"""Viewer: the meshcat scene of one or more runs (``scene``), the loopback-only server
(``server``), the live view (``live``), the self-contained ``replay.html`` (``replay``) and
the legend both show (``legend``).

Above ``studies``: the live view runs an experiment while it shows it.
"""
