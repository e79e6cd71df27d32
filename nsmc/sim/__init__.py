"""Simulation: references and their inverse kinematics (``reference``, cached by ``cache``),
the scenario's effects (``scenario``), the controller's nominal model (``nominal``), the
plant and its compiled step (``plant``, ``native_build``, ``native/``), other simulators as
the plant (``peers``), and the closed loop that owns time (``simulator``).
"""
