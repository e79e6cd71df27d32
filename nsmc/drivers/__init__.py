"""Driving a real robot: the Driver interface, its implementations, the safety layer in front.

``Driver`` (driver.py) is what the simulator's loop drives in place of the simulated plant;
``FrankaDriver`` (franka.py) its first implementation; ``SafetyLayer`` (safety.py) stands in
front of every driver; ``drive`` (drive.py) runs one law on the arm like a real start and end.
"""

from nsmc.drivers.driver import Driver
from nsmc.drivers.safety import SafetyLayer, SafetySettings

#: driver name -> "module:class", imported when chosen (pylibfranka only then)
DRIVERS = {"franka": "nsmc.drivers.franka:FrankaDriver"}

__all__ = ["DRIVERS", "Driver", "SafetyLayer", "SafetySettings"]
