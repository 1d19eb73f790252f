"""Initial positions of n followers in the plane z = 0, without writing them out.

Each function returns an (n, 3) float64 array, row i being follower i's x, y, z, and
``scale`` is a length in metres: ``circle`` (radius ``scale``), ``grid`` (``scale`` apart,
centred on the origin) and ``random`` (uniform in [-scale, scale]^2, seeded). ``LAYOUTS``
are the ``[followers] layout`` of a scenario. docs/scenarios.md, "Scenario files".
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
