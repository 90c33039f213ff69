"""A 3σ residual exclusion detector, registered with trustloc as ``three_sigma``.

At every time step each used link's range residual against the previous estimate,
``z_n = |‖p̂_{t-1} − p°_n‖ − d°_n + μ^f_n| / σ^f_n`` (μ^f, σ^f: trustloc's fitted error
mean and spread of the link), is tested against ``k`` (3 by default): links with
``z_n > k`` get weight 0 for this step's estimate, the others weight 1. Before the first
estimate, or when fewer than ``min_links`` links would remain, every link is kept. After the
estimate the links with ``z_n > k`` against the new estimate are the step's flags. The
detector keeps no memory (its state is an empty dict), so it is a per-step baseline, not a
reputation scheme like TAD.

Importing this module registers the class (``trustloc.plugins.register_detector``); the
package's ``trustloc.plugins`` entry point makes trustloc import it on its first lookup.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trustloc.config import Config, param
from trustloc.detectors import Detector
from trustloc.plugins import register_detector

__all__ = ["ThreeSigmaDetector"]


@register_detector("three_sigma")
@dataclass(frozen=True)
class ThreeSigmaDetector(Detector, Config):
    """Exclude the links whose normalised range residual exceeds ``k``.

    Parameters
    ----------
    k : float
        Exclusion threshold on ``z_n`` (in units of the fitted spread σ^f).
    min_links : int
        Exclude only while at least this many links remain (4: a 3-D fix).
    """

    name = "three_sigma"

    k: float = param(3.0, gt=0.0, doc="exclusion threshold on |residual| / σ^f")
    min_links: int = param(4, ge=1, doc="links kept at least (else no exclusion)")

    def _z(self, links, position_m, ctx) -> np.ndarray:
        """Normalised residuals (B, N); NaN where the position is unknown or the slot empty."""
        d_hat = np.linalg.norm(links.anchor_pos_m - position_m[:, None, :], axis=-1)
        z = np.abs(d_hat - links.range_m + ctx.mu_f_m) / ctx.sigma_f_m
        return np.where(links.mask, z, np.nan)

    def weights(self, state, links, ctx):
        prev = ctx.prev_position_m
        if prev is None:
            return np.where(links.mask, 1.0, 0.0), state
        z = self._z(links, prev, ctx)
        out = links.mask & (z > self.k)                   # False where z is NaN
        keep = links.mask & ~out
        # too few left (or no previous estimate in a row): keep every link of that row
        few = keep.sum(axis=1) < self.min_links
        keep = np.where(few[:, None], links.mask, keep)
        return keep.astype(float), state

    def update(self, state, links, position_m, ctx):
        z = self._z(links, position_m, ctx)
        return links.mask & (z > self.k), state
