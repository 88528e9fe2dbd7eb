"""Code generation: the emulator step of a bundle for real-time targets (issue #17, SPEC §7.3).

* :mod:`rptcal.codegen.c_export` — ``bundle export --format c``: the step as portable C99
  sources (hand-written ports in ``rptcal/codegen/c/`` of the Python runtime's step, with the
  bundle's parameters generated into ``rptcal_params.c``); :func:`~rptcal.codegen.c_export.
  write_c_sources` writes the folder, :func:`~rptcal.codegen.c_export.c_sources` returns its
  files;
* :mod:`rptcal.codegen.c_layout` — the buffers' slot constants and exact C number literals;
* :mod:`rptcal.codegen.c_library` — compile an export into a shared library and call it from
  Python (ctypes), for the equivalence test and the benchmark;
* :mod:`rptcal.codegen.fmu` and :mod:`rptcal.codegen.fmi` — ``--format fmu``: the same C step in
  an FMI 2.0 co-simulation FMU.

The C API is ``rptcal/codegen/c/rptcal_emulator.h``; ``docs/realtime-target.md`` describes how to
bring it onto a target.
"""
