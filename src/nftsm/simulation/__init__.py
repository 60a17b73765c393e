"""Running scenarios: one run (:mod:`~nftsm.simulation.single`), many in parallel
(:mod:`~nftsm.simulation.batch`), the MuJoCo plant (:mod:`~nftsm.simulation.mujoco`) and
python-control interop (:mod:`~nftsm.simulation.interop`)."""
