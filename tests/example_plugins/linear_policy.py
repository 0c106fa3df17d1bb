"""Two deterministic numpy policies registered as policy objects (``uavsim_policies``), for the tests of
policy objects in ``compare``.

``linear``: the best action of a fixed linear score of the env's raw observation (dict format),
masked by the action mask; ``linear-box``: the same score on the normalised box observation.
Both read every field (energy and rate too), as a neural policy would.
"""

import numpy as np

from uavsim import Policy, hookimpl

# A fixed score matrix: fields (cell, x, y, role, region, energy, rate) x actions (UP, DOWN, LEFT, RIGHT, STAY).
W = np.array([[0.30, -0.20, 0.10, 0.00, 0.05],
              [-0.50, 0.40, 0.20, -0.10, 0.00],
              [0.20, 0.10, -0.60, 0.30, 0.00],
              [0.00, 0.30, 0.20, -0.20, 0.10],
              [0.10, -0.10, 0.00, 0.20, 0.00],
              [0.0011, -0.0007, 0.0003, 0.0002, 0.0],
              [-0.40, 0.60, 0.20, -0.30, 0.25]])


def choose(fields, mask):
    """argmax over the allowed actions of ``fields @ W`` (ties: the lowest action)."""
    score = np.where(mask.astype(bool), fields.astype(np.float64) @ W, -np.inf)
    return np.argmax(score, axis=1).astype(np.int64)


def linear(obs):
    return choose(obs["observation"], obs["action_mask"])


def linear_box(obs):
    return choose(obs[:, :7] * [80, 8, 8, 2, 9, 5000, 4], obs[:, 7:])


@hookimpl
def uavsim_policies():
    return [Policy("linear", linear, description="a fixed linear score of the raw observation"),
            Policy("linear-box", linear_box, observation="box", normalize=True,
                   description="a fixed linear score of the normalised box observation")]
