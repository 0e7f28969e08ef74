"""The FMUs of the package: one folder per FMU and the FMI glue they share.

``fmus/<ModelIdentifier>/`` holds that FMU's shell (a thin pythonfmu slave calling the
pure model), its readme and its reference result; :mod:`pendulum3d.fmus.glue` and
:mod:`pendulum3d.fmus.controller` are the glue; :mod:`pendulum3d.fmus.catalogue` lists
the FMUs.  Built archives (``<ModelIdentifier>.fmu``) are written by ``cosim build``
into the working folder's ``fmus/``, never here.
"""
