"""Gallery of constrained and underactuated systems, built on the public API.

Modules: :mod:`.pendulum`, :mod:`.nlink`, :mod:`.sleigh`, :mod:`.rolling_disk`,
:mod:`.cartpole`, :mod:`.acrobot`, :mod:`.trailer`, :mod:`.bicycle` (Whipple benchmark; not in the
gallery: it takes seconds to build); tools :mod:`.mechanics_interop`
(sympy.physics.mechanics import) and :mod:`.gallery` (``run_demo``; ``ukdyn gallery NAME`` on
the command line).  Constraint stabilization and the feasibility of a prescribed motion are
core capabilities, :mod:`ukdyn.stabilization` and :mod:`ukdyn.feasibility` (the old
``ukdyn.systems.stabilization`` and ``ukdyn.systems.tracking`` re-export them).
"""

from .gallery import DEMOS, run_demo

__all__ = ["DEMOS", "run_demo"]
