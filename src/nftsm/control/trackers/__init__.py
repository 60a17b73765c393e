"""Kinematic trackers, one module each, registered in :mod:`nftsm.control.tracking`: the paper's
back-stepping law (7) (the default), pure pursuit, Regulated Pure Pursuit and LQR on the error
dynamics; and a nonlinear MPC (:mod:`nftsm.control.trackers.nmpc`, CasADi), which is not a
compiled tracker and is not registered."""
