"""Robots: a URDF, a shipped name or an example-robot-data name turned into a checked
Pinocchio model (``robot``), the file checks that run before Pinocchio parses it
(``validate``), and generated serial chains of any length (``chain``).

The lowest wing: it imports only ``nsmc.errors``.
"""
