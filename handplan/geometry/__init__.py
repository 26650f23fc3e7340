"""Surfaces, contact kinematics and the contact solve: the geometry layer (depends on nothing else of handplan)."""
