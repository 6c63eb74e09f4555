"""The typed settings the networks and the SAC learner are built from, free of torch.

:class:`ssoc.config.RunConfig` is the flat wire format (config.json, ``--set``); it derives these views
(``encoder_config()``, ``sac_config()``). They live here, not beside the code that reads them, so that
``import ssoc.config`` imports no torch. ``ssoc.nets.EncoderConfig`` and ``ssoc.agents.sac.SACConfig`` are the
same classes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = ["EncoderConfig", "SACConfig"]


@dataclass
class EncoderConfig:
    """Sizes of the observation encoder. Defaults are the corridor settings (36x64 frames, K=10)."""

    kind: str = "auto"  # auto | image | nature | mlp
    conv_channels: Sequence[int] = (32, 64, 64)
    conv_kernels: Sequence[int] = (5, 3, 3)  # Duckietown: third kernel 2
    conv_strides: Sequence[int] = (2, 2, 1)
    frame_features: int = 64
    temporal_layers: int = 6  # Duckietown: seven
    temporal_channels: int = 64
    temporal_kernel: int = 3
    state_dim: int = 256
    mlp_hidden: Sequence[int] = (256, 256)
    extra_embed: int = 32
    extras: dict[str, int] = field(default_factory=dict)  # filled from the observation space


@dataclass
class SACConfig:
    """One SAC learner's settings (:class:`ssoc.agents.sac.SACLearner`)."""

    gamma: float = 0.99
    tau: float = 0.005
    lr: float = 3e-4
    batch_size: int = 16
    init_alpha: float = 1.0
    autotune_alpha: bool = True
    target_entropy: float | None = None  # None: -dim(A) (continuous), scale * log|A| (discrete)
    target_entropy_scale: float = 0.98  # discrete only (Christodoulou 2019 uses 0.98)
    hidden: tuple[int, ...] = (256,)
    action_embed: int = 64
    shared_encoder: bool = True
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
