"""Baseline policies for ``DrillString-v0``: the paper's PI (eq. 3) and dynamic-WOB (eq. 4) controllers."""

from .policies import DynamicWOBPolicy, PIPolicy, paper_gains

__all__ = ["PIPolicy", "DynamicWOBPolicy", "paper_gains"]
