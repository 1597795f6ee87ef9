"""Chunk sizes for run functions with a batched entry point (``fn.batch``).

A run function that can simulate many worlds in one call (see
:func:`hmas.campaign.run_campaign`: ``fn.batch(config, items)``) is fastest with one large
chunk per worker; :func:`batched_options` sizes the chunks so.
"""

from __future__ import annotations

import math
from dataclasses import replace

from hmas.campaign.runner import CampaignOptions, default_workers
from hmas.errors import InvalidInputError

__all__ = ["BATCH_MAX", "batched_options"]

BATCH_MAX = 64
"""Default largest chunk of runs sent to a batched entry point in one call."""


def batched_options(campaign: CampaignOptions | None, runs: int,
                    max_chunk: int = BATCH_MAX) -> CampaignOptions:
    """Campaign options whose chunks feed a batched run function.

    Parameters
    ----------
    campaign : CampaignOptions or None
        The caller's options (None: the defaults).
    runs : int
        Runs of the campaign (>= 1).
    max_chunk : int
        Largest chunk (>= 1).

    Returns
    -------
    CampaignOptions
        ``campaign`` unchanged if it fixes ``chunk_size``; otherwise a copy with one chunk of
        about ``runs / workers`` runs per worker, at most ``max_chunk``. The chunking never
        changes a stored metric when the batched path equals the one-run path world by world.
    """
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise InvalidInputError(f"runs must be an integer >= 1, got {runs!r}")
    if isinstance(max_chunk, bool) or not isinstance(max_chunk, int) or max_chunk < 1:
        raise InvalidInputError(f"max_chunk must be an integer >= 1, got {max_chunk!r}")
    opts = campaign or CampaignOptions()
    if opts.chunk_size is not None:
        return opts
    workers = opts.workers or default_workers()
    return replace(opts, chunk_size=max(1, min(max_chunk, math.ceil(runs / workers))))
