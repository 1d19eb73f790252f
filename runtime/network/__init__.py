"""The network room (face to be written)."""
