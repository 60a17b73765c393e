"""Kinematic trackers, one module each, registered in :mod:`nftsm.control.tracking`: the paper's
back-stepping law (7) (the default), pure pursuit, Regulated Pure Pursuit, LQR on the error
dynamics, and a nonlinear MPC (:mod:`nftsm.control.trackers.nmpc`, CasADi) that plans in Python
at its own rate (a planned tracker)."""
