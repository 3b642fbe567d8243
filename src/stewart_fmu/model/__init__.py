"""The Stewart platform model: parameters, kinematics, Lagrangian dynamics, friction, plant."""
