"""The transport room (face to be written)."""
