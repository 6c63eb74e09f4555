"""Sequential Soft Option Critic (SSOC)."""
__version__ = "0.1.0"
