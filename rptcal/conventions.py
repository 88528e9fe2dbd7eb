"""The names every part of rptcal shares (SPEC §1): operating modes, test setups, drivetrains,
machines of the emulator setup and the DTC calibration's reference torque.

One definition each; modules import them from here.
"""

from __future__ import annotations

__all__ = ["MODES", "SETUPS", "RUNNERS", "COMPONENTS", "REFERENCES"]

#: Operating modes of the reversible pump-turbine.
MODES = ("pump", "turbine")
#: Test setups: the hydraulic test setup (a) and the emulator setup (b) (Table 2).
SETUPS = ("hydraulic", "emulator")
#: The two contra-rotating drivetrains.
RUNNERS = ("runner1", "runner2")
#: The machines of an emulator drivetrain: the induction machine and the AF-PMSM.
COMPONENTS = ("im", "pmsm")
#: The desired torque the DTC calibration delivers: the sensor (shaft) or the air-gap torque.
REFERENCES = ("shaft", "airgap")
