"""The hand, the hand catalogue, objects, motions and the initial grasp: the model layer (on geometry)."""
