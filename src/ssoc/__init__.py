"""Sequential Soft Option Critic (SSOC)."""

__version__ = "0.1.0"

from ssoc import envs as envs  # noqa: F401,E402  (registers the Gymnasium ids)
