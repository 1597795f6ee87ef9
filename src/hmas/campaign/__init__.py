"""Monte Carlo campaigns: seeded runs over an executor, written to a resumable SQLite store."""

from hmas.campaign.progress import Progress
from hmas.campaign.runner import (
    BACKENDS,
    CampaignOptions,
    CampaignResult,
    RunOutput,
    default_workers,
    make_executor,
    max_local_workers,
    record_campaigns,
    run_campaign,
    shared_executor,
)
from hmas.campaign.seeds import derive_seed, run_rng
from hmas.campaign.store import ResultStore, StoreError, config_hash, to_jsonable

__all__ = [
    "BACKENDS",
    "CampaignOptions",
    "CampaignResult",
    "Progress",
    "ResultStore",
    "RunOutput",
    "StoreError",
    "config_hash",
    "default_workers",
    "derive_seed",
    "make_executor",
    "max_local_workers",
    "record_campaigns",
    "run_campaign",
    "run_rng",
    "shared_executor",
    "to_jsonable",
]
