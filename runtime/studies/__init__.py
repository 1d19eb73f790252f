"""The studies room (face to be written)."""
