"""Experiment campaigns: the paper's protocol (days x controllers x error levels x patterns)."""
from thermalsim.campaign.plan import Campaign, RunSpec, load_campaign

__all__ = ["Campaign", "RunSpec", "load_campaign"]
