"""The paper's models: odd powers, the robot (eqs (4)-(6), (12)-(15), (26)), references,
disturbances and the finite-time settling analysis (eq (18))."""
