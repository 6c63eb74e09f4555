"""Sequential Soft Option Critic (SSOC): the algorithm, its environments, its baselines and the paper's experiments.

Python API: :func:`ssoc.train` and :func:`ssoc.load` (:mod:`ssoc.api`); wrappers for your own environments in
:mod:`ssoc.wrappers` (docs/own-env.md).
"""

__version__ = "0.1.0"

from ssoc import envs as envs  # noqa: F401,E402  (registers the Gymnasium ids)
from ssoc.api import load, train  # noqa: E402

__all__ = ["load", "train"]
