"""The results room (face to be written)."""
