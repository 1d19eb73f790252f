"""The wire room (face to be written)."""
