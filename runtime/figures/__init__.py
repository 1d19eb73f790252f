"""The figures room (face to be written)."""
