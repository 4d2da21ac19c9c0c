"""Golden values: numbers produced by ukdyn itself (not by an independent reference), in one place.

Each value says how it was made. A test that compares against one of these checks that the code
did not change; the independent checks (the paper's printed digits, analytic solutions, KKT solves)
live in the tests themselves. A change of one of these values needs an explanation in the commit.
"""

# Tables 4-5 by ``ukdyn.robots.paper_study.run_tracking`` (ukdyn.simulate: RK4, dt = 5e-3 s,
# T = 5 s, exact initial conditions θ0 = -π/2, v0 = -0.04π, ω0 = -0.02π), Eq. (100), numpy 2.x.
# x_RMS ~ 1e-11 m is rounding-level: it moves by ~1e-4 relative with the order of floating-point
# operations (tests compare it to 3e-4); y_RMS is stable to 1e-6 relative.
PAPER_RMS_OURS = {"ellipse": {"x_rms": 1.99692e-11, "y_rms": 3.441735e-05},
                  "eight": {"x_rms": 1.53296e-10, "y_rms": 1.551989e-05}}

# y_RMS of the ellipse by ukdyn.simulate to full precision (same run as above); the compiled path
# matches it to 5e-8 relative, the conditioning floor of this number (a 1-ulp change of θ0 alone
# moves it by up to 3.5e-8).
ELLIPSE_Y_RMS_SIMULATE = 3.441735231883636e-05
