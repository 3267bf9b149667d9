"""Online intention estimation: motion validation and the hidden Markov model."""

from ._estimate import IRRATIONAL, UNKNOWN, Estimate
from ._estimator import Estimator
from ._hmm import IntentionHMM
from ._params import PRESETS, Params

__all__ = ["IRRATIONAL", "PRESETS", "UNKNOWN", "Estimate", "Estimator", "IntentionHMM", "Params"]
