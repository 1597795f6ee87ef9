"""Monte Carlo campaigns: seeded runs over an executor, written to a resumable SQLite store."""

from hmas.campaign.runner import (
    BACKENDS,
    CampaignOptions,
    CampaignResult,
    make_executor,
    run_campaign,
)
from hmas.campaign.seeds import derive_seed, run_rng
from hmas.campaign.store import ResultStore, config_hash, to_jsonable

__all__ = [
    "BACKENDS",
    "CampaignOptions",
    "CampaignResult",
    "ResultStore",
    "config_hash",
    "derive_seed",
    "make_executor",
    "run_campaign",
    "run_rng",
    "to_jsonable",
]
