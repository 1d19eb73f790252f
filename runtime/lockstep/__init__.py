"""The lockstep room (face to be written)."""
