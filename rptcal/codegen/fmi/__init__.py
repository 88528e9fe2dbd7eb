"""The FMI 2.0 co-simulation wrapper of the C step (SPEC §7.3; :mod:`rptcal.codegen.fmu`).

* ``rptcal_fmu.c`` — the wrapper (C99): the FMI 2.0 functions around ``rptcal_emulator.h``;
* :mod:`~rptcal.codegen.fmi.variables` — the FMU's variables, one table for the C wrapper
  (the generated ``rptcal_fmu_vars.h``) and the modelDescription;
* :mod:`~rptcal.codegen.fmi.model_description` — ``modelDescription.xml``;
* :mod:`~rptcal.codegen.fmi.host_build` — the shared library for the host platform;
* ``host/fmi2Functions.h`` — the FMI 2.0 interface for a host build without the standard's
  headers (never put into an FMU).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["TEMPLATE_DIR"]

#: The folder of the wrapper's C source.
TEMPLATE_DIR = Path(__file__).parent
