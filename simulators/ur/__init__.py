"""A Universal Robots e-Series controller simulator: kinematics first."""
