"""Per-run seeds derived from one campaign seed with ``numpy.random.SeedSequence``."""

from __future__ import annotations

import numpy as np

# numpy >= 2 imports numpy.random on first attribute access (~15 ms). Importing it here, in
# the driver, means a worker forked from it inherits the module and its first derive_seed
# does not pay that import on the campaign's critical path.
from numpy.random import SeedSequence, default_rng

from hmas.errors import InvalidConfigError

__all__ = ["derive_seed", "run_rng"]


def derive_seed(campaign_seed: int, run_index: int, stream: int = 0) -> int:
    """The seed of run ``run_index``: ``SeedSequence(campaign_seed, spawn_key=(stream, i))``.

    Any run can be recomputed alone from ``(campaign_seed, run_index)``; ``stream`` separates
    independent campaigns sharing one seed (e.g. the SA and MA arms of a test).
    """
    for name, v in (("campaign_seed", campaign_seed), ("run_index", run_index),
                    ("stream", stream)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise InvalidConfigError(f"{name} must be an integer >= 0, got {v!r}")
    ss = SeedSequence(int(campaign_seed), spawn_key=(int(stream), int(run_index)))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


def run_rng(run_seed: int) -> np.random.Generator:
    """The generator a run uses: ``numpy.random.default_rng(run_seed)``."""
    return default_rng(int(run_seed))
