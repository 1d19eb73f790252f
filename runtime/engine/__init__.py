"""The engine room (face to be written)."""
