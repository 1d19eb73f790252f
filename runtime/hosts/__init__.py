"""The hosts room (face to be written)."""
