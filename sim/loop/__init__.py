"""The closed loop: the plants (derived, the paper's Eq. 9, MuJoCo), the hardware between
the controller and the robot, the generated controllers loaded on the host, and the
simulation that closes the loop."""
