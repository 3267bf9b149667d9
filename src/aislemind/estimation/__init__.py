"""Online intention estimation: motion validation and the hidden Markov model."""

from ._estimate import IRRATIONAL, UNKNOWN, Estimate

__all__ = ["IRRATIONAL", "UNKNOWN", "Estimate"]
