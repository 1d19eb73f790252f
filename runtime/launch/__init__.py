"""The launch room (face to be written)."""
