"""Printers of the generated module, one job each.

:mod:`.scalar` (SymPy expressions and their CSE blocks as Python text), :mod:`.signals` (the
time-only values of the reference and the unwrapped angle signals), :mod:`.closed_loop` (the
closed loop's functions ``prepare``, ``timeblock``, ``_rhs``, ``rhs``, ``posres``, ``outputs``),
:mod:`.rk` (the Runge–Kutta rollout ``_run``), :mod:`.simd` (the SIMD batch kernel ``_vrhs``,
``_runv``, ``_vfix``) and :mod:`.c` (the same functions as C, for the ahead-of-time path).  The
offsets come from :mod:`ukdyn.fast.layout`; :mod:`ukdyn.fast.codegen` assembles the module.
"""
