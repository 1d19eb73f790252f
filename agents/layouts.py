"""Initial positions of n followers in the plane z = 0, without writing them out.

Every function returns an (n, 3) float64 array (row i: follower i's x, y, z); ``scale`` is
a length in metres. The ``[followers] layout`` of a scenario (``LAYOUTS``).

- ``circle(n, scale)``: on a circle of radius ``scale``, follower i at angle 2 pi i / n.
- ``grid(n, scale)``: row by row on a square grid of ``ceil(sqrt(n))`` columns, ``scale``
  apart, centred on the origin.
- ``random(n, scale, seed)``: uniform in the square [-scale, scale]^2, from
  ``default_rng(seed)``.
"""

from __future__ import annotations

import math

import numpy as np


def circle(n: int, scale: float = 1.0) -> np.ndarray:
    angle = 2.0 * np.pi * np.arange(n) / n
    return np.column_stack([scale * np.cos(angle), scale * np.sin(angle), np.zeros(n)])


def grid(n: int, scale: float = 1.0) -> np.ndarray:
    cols = max(1, math.ceil(math.sqrt(n)))
    rows = math.ceil(n / cols)
    i = np.arange(n)
    x = (i % cols - (cols - 1) / 2.0) * scale
    y = ((rows - 1) / 2.0 - i // cols) * scale
    return np.column_stack([x, y, np.zeros(n)])


def random(n: int, scale: float = 1.0, seed: int = 0) -> np.ndarray:
    xy = np.random.default_rng(seed).uniform(-scale, scale, size=(n, 2))
    return np.column_stack([xy, np.zeros(n)])


LAYOUTS = {"circle": circle, "grid": grid, "random": random}
