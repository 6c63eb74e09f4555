"""Encoders and heads, as in the paper's "Details on the Network Architecture".

Observations reach the networks as dicts of tensors (see :func:`obs_to_tensors`):

* stacked images ``(B, K, H, W, C)`` uint8 go through :class:`ImageSequenceEncoder` (the paper's encoder:
  one shared 2D CNN applied to each of the K frames, a 64-d projection per frame, 1D convolutions over the
  K axis, a 256-d state vector) or :class:`NatureCNN` (Atari: the K gray frames as channels);
* vector inputs of an image observation (instruction one-hot, goal id) are embedded by a linear+ReLU layer
  and concatenated to the state vector;
* a plain vector observation (Pendulum, CartPole) goes through :class:`MLPEncoder`.

Heads take the encoder's state vector: :class:`GaussianPolicy` (tanh-squashed), :class:`QHead` (the action
passes through linear+ReLU layers before the concatenation), :class:`TerminationHead` (Q architecture +
sigmoid), and their discrete counterparts :class:`CategoricalPolicy` / :class:`DiscreteQHead`.
An optional ``cond`` input (the option one-hot of the Soft Option Critic) is embedded like the action.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.optim.optimizer import register_optimizer_step_post_hook

from ssoc.errors import UserError
from ssoc.specs import EncoderConfig

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
IMAGE_KEY = "image"

# --------------------------------------------------------------------------------------------------- speed paths
# Implementation shortcuts that leave every output unchanged (to float rounding): ImageSequenceEncoder.forward_pair
# encodes the frames that s and s' share once (the SAC update), ImageSequenceEncoder._cached_forward re-encodes only
# the new frames of a stack while a frozen encoder acts, and acting skips the log-probability it does not use.
# ``plain_paths()`` turns them off: the code then computes what it computed before them, the same way (benchmarks
# measure before and after in one run; tests compare the two).
_FAST_PATHS = True


def fast_paths() -> bool:
    """Whether the speed paths are on (outside :func:`plain_paths`)."""
    return _FAST_PATHS


@contextmanager
def plain_paths(enabled: bool = True) -> Iterator[None]:
    """Within the block (when ``enabled``), encoders take their plain paths: no frame reuse, no acting cache."""
    global _FAST_PATHS
    prev = _FAST_PATHS
    _FAST_PATHS = prev and not enabled
    try:
        yield
    finally:
        _FAST_PATHS = prev


def _count_optimizer_step(optimizer: torch.optim.Optimizer, args: Any, kwargs: Any) -> None:
    """Stamp each parameter an optimizer step went over: fused Adam writes parameters without bumping their
    autograd version counters, so :func:`_weights_key` reads this stamp as well."""
    for group in optimizer.param_groups:
        for p in group["params"]:
            p._ssoc_steps = getattr(p, "_ssoc_steps", 0) + 1


register_optimizer_step_post_hook(_count_optimizer_step)


def _weights_key(module: nn.Module) -> tuple[tuple, bool]:
    """A key that changes whenever a parameter of ``module`` may have changed, and whether all are frozen
    (``requires_grad=False``). The key reads each parameter's optimizer-step stamp, its autograd version counter
    (any in-place write under autograd: ``load_state_dict``, polyak ``lerp_``, ``copy_``, ``add_``) and its storage
    (``.to``, ``param.data = ...``). Writes through ``param.data`` in place are invisible: call
    :func:`clear_frame_caches` after those."""
    slots = module.__dict__.get("_param_slots")
    if slots is None:  # where each parameter is registered (module.parameters() costs ~50 us per call)
        slots = module.__dict__["_param_slots"] = [
            (m._parameters, n) for m in module.modules() for n, p in m._parameters.items() if p is not None
        ]
    params = [d[n] for d, n in slots]
    key = tuple((p._version, getattr(p, "_ssoc_steps", 0), p.data_ptr()) for p in params)
    return key, not any(p.requires_grad for p in params)


def _run_inference(seq: nn.Sequential, h: torch.Tensor) -> torch.Tensor:
    """``seq(h)`` without gradients, calling the functional ops directly and ReLU in place (acting at batch 1 is
    dominated by per-call overhead); layers it does not know are called as modules."""
    for i, layer in enumerate(seq):
        if type(layer) is nn.Conv2d and layer.padding_mode == "zeros":
            h = F.conv2d(h, layer.weight, layer.bias, layer.stride, layer.padding, layer.dilation, layer.groups)
        elif type(layer) is nn.Conv1d and layer.padding_mode == "zeros":
            h = F.conv1d(h, layer.weight, layer.bias, layer.stride, layer.padding, layer.dilation, layer.groups)
        elif type(layer) is nn.Linear:
            h = F.linear(h, layer.weight, layer.bias)
        elif type(layer) is nn.ReLU:
            h = h.relu_() if i else h.relu()  # never in place on the caller's tensor
        elif type(layer) is nn.Flatten:
            h = h.flatten(layer.start_dim, layer.end_dim)
        else:
            h = layer(h)
    return h


@dataclass
class _FrameCache:
    frames: np.ndarray  # (K, H, W, C) uint8, a copy of the last stack
    feats: torch.Tensor  # (K, frame_features)
    out: torch.Tensor  # (1, state_dim)
    key: tuple  # _weights_key of the encoder when computed


def clear_frame_caches(module: nn.Module) -> None:
    """Drop the acting caches of every paper encoder in ``module`` (at an episode start; they are rebuilt from the
    next observation alone, so they never enter a checkpoint)."""
    for m in module.modules():
        if isinstance(m, ImageSequenceEncoder):
            m._act_cache = None


def _host_frames(frames: torch.Tensor) -> np.ndarray | None:
    """The (K, H, W, C) host array of a one-stack batch: the tensor itself on CPU, else the numpy array
    :func:`obs_to_tensors` made it from (None where there is none)."""
    if frames.device.type == "cpu":
        return frames[0].numpy()
    host = getattr(frames, "_ssoc_host", None)
    return None if host is None else host.reshape(frames.shape[1:])


def _mlp(in_dim: int, hidden: Sequence[int], out_dim: int | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    if out_dim is not None:
        layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


class ImageSequenceEncoder(nn.Module):
    """Shared per-frame 2D CNN -> 64-d frame features -> 1D convs over the K frames -> state vector."""

    def __init__(self, frame_shape: tuple[int, int, int, int], cfg: EncoderConfig) -> None:
        super().__init__()
        k, h, w, c = frame_shape
        convs: list[nn.Module] = []
        ch = c
        for out, ks, st in zip(cfg.conv_channels, cfg.conv_kernels, cfg.conv_strides, strict=True):
            convs += [nn.Conv2d(ch, out, ks, st), nn.ReLU()]
            ch = out
        self.cnn = nn.Sequential(*convs, nn.Flatten())
        with torch.no_grad():
            n_flat = self.cnn(torch.zeros(1, c, h, w)).shape[1]
        self.frame_proj = nn.Sequential(nn.Linear(n_flat, cfg.frame_features), nn.ReLU())
        temporal: list[nn.Module] = []
        ch = cfg.frame_features
        pad = cfg.temporal_kernel // 2
        for _ in range(cfg.temporal_layers):
            temporal += [nn.Conv1d(ch, cfg.temporal_channels, cfg.temporal_kernel, padding=pad), nn.ReLU()]
            ch = cfg.temporal_channels
        self.temporal = nn.Sequential(*temporal, nn.Flatten())
        with torch.no_grad():
            n_t = self.temporal(torch.zeros(1, cfg.frame_features, k)).shape[1]
        self.out = nn.Sequential(nn.Linear(n_t, cfg.state_dim), nn.ReLU())
        self.k, self.out_dim = k, cfg.state_dim
        self._act_cache: _FrameCache | None = None  # acting: per-frame features of the last stack (not state)

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        """The 2D CNN and the frame projection on single frames: (N, H, W, C) uint8 -> (N, frame_features)."""
        return self.frame_proj(self.cnn(frames.permute(0, 3, 1, 2).float().div_(255.0)))

    def stack_features(self, feats: torch.Tensor) -> torch.Tensor:
        """The 1D convolutions over the K axis and the output layer: (B, K, frame_features) -> (B, state_dim)."""
        return self.out(self.temporal(feats.transpose(1, 2)))

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        b, k, h, w, c = frames.shape
        if b == 1 and _FAST_PATHS and not torch.is_grad_enabled():
            out = self._cached_forward(frames)
            if out is not None:
                return out
        return self.stack_features(self.frame_features(frames.reshape(b * k, h, w, c)).reshape(b, k, -1))

    def forward_pair(self, frames: torch.Tensor, next_frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(self(frames), self(next_frames))`` with every frame the two batches share encoded once.

        A transition's s' repeats K-1 frames of s (``next_frames[i, :-1] == frames[i, 1:]``, which FrameStack
        guarantees within an episode): the per-frame features of s' are those of s shifted by one plus the
        features of s''s newest frame. Samples where the frames do not overlap are encoded whole. The first
        output carries gradients as ``self(frames)`` would; the second is computed without gradients (the
        online encoder's s' features, which SAC uses only under ``no_grad`` for the target's action)."""
        b, k, h, w, c = frames.shape
        if not _FAST_PATHS:
            with torch.no_grad():
                s_next = self(next_frames)
            return self(frames), s_next
        f = self.frame_features(frames.reshape(b * k, h, w, c)).reshape(b, k, -1)
        s = self.stack_features(f)
        with torch.no_grad():
            nf = torch.cat([f[:, 1:].detach(), self.frame_features(next_frames[:, -1])[:, None]], dim=1)
            apart = (next_frames[:, :-1] != frames[:, 1:]).reshape(b, -1).any(1).nonzero().squeeze(1)
            if len(apart):
                nf[apart] = self.frame_features(next_frames[apart].reshape(-1, h, w, c)).reshape(len(apart), k, -1)
            s_next = self.stack_features(nf)
        return s, s_next

    def _cached_forward(self, frames: torch.Tensor) -> torch.Tensor | None:
        """One stack without gradients through a *frozen* encoder, encoding only the frames new since the last call.

        The cache holds the last stack (a host copy), its per-frame features and output, and a key of the weights
        (:func:`_weights_key`). A frame's features depend on the frame alone, so where the new stack's leading
        frames equal the cached stack's trailing ones (the stack moved on by ``d`` frames: ``d = 1`` acting step by
        step, ``d = 0`` the same stack asked again, e.g. by an option's actor and then its beta on the same
        encoder) their features are reused; changed weights, a new episode or any other stack start afresh.

        Every frame is encoded alone (a batch of one), so a stack's output is the same bits whether or not its
        frames came from the cache: it depends on the observation and the weights only, never on what was asked
        before (a resumed run acts exactly as the uninterrupted one; batches of K frames round differently).
        That pays only where the weights stay fixed from call to call, so the cache serves encoders whose
        parameters all have ``requires_grad=False`` (SSOC's frozen options); the others, which change at every
        update, return None here and take the plain path. None too where the frames' host copy is not at hand
        (device tensors not made by :func:`obs_to_tensors`): comparing on the device would cost a round trip."""
        key, frozen = _weights_key(self)
        if not frozen:
            return None
        host = _host_frames(frames)
        if host is None:
            return None
        c, k = self._act_cache, self.k
        if c is not None and c.key == key and np.array_equal(host, c.frames):
            return c.out
        feats: list[torch.Tensor | None] = [None] * k
        if c is not None and c.key == key:
            for d in range(1, k):  # the stack moved on by d frames: its first k - d are the cache's last k - d
                if np.array_equal(host[0], c.frames[d]) and np.array_equal(host[: k - d], c.frames[d:]):
                    feats[: k - d] = c.feats[d:].unbind(0)
                    break
        for i in range(k):
            if feats[i] is None:
                same_as_previous = i > 0 and np.array_equal(host[i], host[i - 1])  # reset padding repeats frame 0
                feats[i] = feats[i - 1] if same_as_previous else self._one_frame(frames[0, i : i + 1])
        stacked = torch.stack(feats)
        out = _run_inference(self.out, _run_inference(self.temporal, stacked.T[None]))
        self._act_cache = _FrameCache(host.copy(), stacked, out, key)
        return out

    def _one_frame(self, frame: torch.Tensor) -> torch.Tensor:
        """:meth:`frame_features` of one frame (1, H, W, C) -> (frame_features,), without module-call overhead."""
        x = frame.permute(0, 3, 1, 2).float().div_(255.0)
        return _run_inference(self.frame_proj, _run_inference(self.cnn, x))[0]


class NatureCNN(nn.Module):
    """Nature-DQN CNN (Mnih et al. 2015) on K stacked 84x84 gray frames, 512-d output."""

    def __init__(self, frame_shape: tuple[int, int, int, int], out_dim: int = 512) -> None:
        super().__init__()
        k, h, w, c = frame_shape
        self.cnn = nn.Sequential(
            nn.Conv2d(k * c, 32, 8, 4), nn.ReLU(),
            nn.Conv2d(32, 64, 4, 2), nn.ReLU(),
            nn.Conv2d(64, 64, 3, 1), nn.ReLU(),
            nn.Flatten(),
        )  # fmt: skip
        with torch.no_grad():
            n_flat = self.cnn(torch.zeros(1, k * c, h, w)).shape[1]
        self.out = nn.Sequential(nn.Linear(n_flat, out_dim), nn.ReLU())
        self.out_dim = out_dim

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        b, k, h, w, c = frames.shape
        x = frames.permute(0, 1, 4, 2, 3).reshape(b, k * c, h, w).float().div_(255.0)
        return self.out(self.cnn(x))


class MLPEncoder(nn.Module):
    def __init__(self, in_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.net = _mlp(in_dim, hidden)
        self.out_dim = hidden[-1] if hidden else in_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x.float().flatten(1))


class ObservationEncoder(nn.Module):
    """Encodes a dict of observation tensors into one state vector (image/vector + embedded extras)."""

    def __init__(self, observation_space: gym.Space, cfg: EncoderConfig) -> None:
        super().__init__()
        spaces = (
            dict(observation_space.spaces)
            if isinstance(observation_space, gym.spaces.Dict)
            else {IMAGE_KEY if _is_frames(observation_space) else "obs": observation_space}
        )
        main_key = IMAGE_KEY if IMAGE_KEY in spaces else ("obs" if "obs" in spaces else None)
        if main_key is None:
            raise ValueError(f"observation space needs an '{IMAGE_KEY}' or 'obs' entry, got {list(spaces)}")
        main = spaces[main_key]
        kind = cfg.kind
        if kind == "auto":
            kind = "image" if _is_frames(main) else "mlp"
        if kind == "image":
            self.main: nn.Module = ImageSequenceEncoder(_frames_shape(main), cfg)
        elif kind == "nature":
            self.main = NatureCNN(_frames_shape(main))
        elif kind == "mlp":
            self.main = MLPEncoder(int(np.prod(main.shape)), cfg.mlp_hidden)
        else:
            raise ValueError(f"unknown encoder kind {cfg.kind!r} (auto, image, nature, mlp)")
        self.main_key = main_key
        self.extra_keys = sorted(k for k in spaces if k != main_key)
        self.extras = nn.ModuleDict(
            {
                k: nn.Sequential(nn.Linear(int(np.prod(spaces[k].shape)), cfg.extra_embed), nn.ReLU())
                for k in self.extra_keys
            }
        )
        self.out_dim = self.main.out_dim + cfg.extra_embed * len(self.extra_keys)

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self._with_extras(self.main(obs[self.main_key]), obs)

    def _with_extras(self, s: torch.Tensor, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        if not self.extra_keys:
            return s
        return torch.cat([s] + [self.extras[k](obs[k].float().flatten(1)) for k in self.extra_keys], dim=1)

    def forward_pair(
        self, obs: Mapping[str, torch.Tensor], next_obs: Mapping[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(self(obs), self(next_obs))``, the second without gradients; the paper encoder encodes the frames
        the two stacks share once (:meth:`ImageSequenceEncoder.forward_pair`). Valid only where both are wanted
        under the *same* weights."""
        if not isinstance(self.main, ImageSequenceEncoder):
            with torch.no_grad():
                s_next = self(next_obs)
            return self(obs), s_next
        s, s_next = self.main.forward_pair(obs[self.main_key], next_obs[self.main_key])
        with torch.no_grad():
            s_next = self._with_extras(s_next, next_obs)
        return self._with_extras(s, obs), s_next


def _is_frames(space: gym.Space) -> bool:
    return isinstance(space, gym.spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 4


def _frames_shape(space: gym.Space) -> tuple[int, int, int, int]:
    if not _is_frames(space):
        raise UserError(
            f"image encoders need stacked uint8 frames (K, H, W, C), got {space}: set encoder=mlp (or auto) for "
            "vector observations, and frame_stack >= 1 for images"
        )
    return tuple(int(d) for d in space.shape)  # type: ignore[return-value]


def obs_to_tensors(obs: object, observation_space: gym.Space, device: torch.device | str) -> dict:
    """Numpy observation (single or batched) -> dict of tensors with a batch axis, as encoders expect."""
    if isinstance(observation_space, gym.spaces.Dict):
        items = {k: (obs[k], observation_space[k]) for k in observation_space.spaces}  # type: ignore[index]
    else:
        items = {(IMAGE_KEY if _is_frames(observation_space) else "obs"): (obs, observation_space)}
    out = {}
    for k, (v, sp) in items.items():
        a = np.asarray(v)
        t = torch.as_tensor(a, device=device)
        if t.ndim == len(sp.shape):
            t = t.unsqueeze(0)
        if t.device.type != "cpu" and t.shape[0] == 1 and _is_frames(sp):
            t._ssoc_host = a  # lets the acting cache compare frames on the host (no device round trip)
        out[k] = t
    return out


# --------------------------------------------------------------------------------------------------- heads


class Embedding(nn.Module):
    """Linear+ReLU layers for the action (and the SOC option one-hot) before concatenation."""

    def __init__(self, in_dim: int, out_dim: int = 64) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_dim, out_dim), nn.ReLU())
        self.out_dim = out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class GaussianPolicy(nn.Module):
    """Outputs (mu, log sigma); a = tanh(x), x ~ N(mu, sigma^2), with the exact log-prob correction."""

    def __init__(self, in_dim: int, act_dim: int, hidden: Sequence[int] = (256,), cond_dim: int = 0) -> None:
        super().__init__()
        self.cond = Embedding(cond_dim) if cond_dim else None
        d = in_dim + (self.cond.out_dim if self.cond else 0)
        self.trunk = _mlp(d, hidden)
        self.mu = nn.Linear(hidden[-1] if hidden else d, act_dim)
        self.log_std = nn.Linear(hidden[-1] if hidden else d, act_dim)

    def forward(self, s: torch.Tensor, cond: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        if self.cond is not None:
            s = torch.cat([s, self.cond(cond)], dim=1)
        h = self.trunk(s)
        return self.mu(h), self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(
        self, s: torch.Tensor, cond: torch.Tensor | None = None, deterministic: bool = False
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised tanh-Gaussian sample and its log-probability (summed over action dims)."""
        mu, log_std = self(s, cond)
        if deterministic:
            x = mu
        else:
            x = mu + log_std.exp() * torch.randn_like(mu)
        return torch.tanh(x), tanh_gaussian_log_prob(x, mu, log_std)

    def act(self, s: torch.Tensor, cond: torch.Tensor | None = None, deterministic: bool = False) -> torch.Tensor:
        """The action of :meth:`sample` (the same random draw) without the log-probability acting does not use."""
        mu, log_std = self(s, cond)
        return torch.tanh(mu if deterministic else mu + log_std.exp() * torch.randn_like(mu))

    def distribution(self, s: torch.Tensor, cond: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, sigma) of the pre-tanh Gaussian, for plots of each option's action distribution."""
        mu, log_std = self(s, cond)
        return mu, log_std.exp()


def tanh_gaussian_log_prob(x: torch.Tensor, mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log pi(tanh(x)) for x ~ N(mu, sigma^2): Gaussian log-density minus log|d tanh/dx| = log(1 - tanh(x)^2).

    log(1 - tanh(x)^2) is computed as 2 (log 2 - x - softplus(-2x)), which is exact and stable for large |x|.
    """
    z = (x - mu) / log_std.exp()
    log_n = -0.5 * z.pow(2) - log_std - 0.5 * math.log(2 * math.pi)
    log_det = 2.0 * (math.log(2.0) - x - F.softplus(-2.0 * x))
    return (log_n - log_det).sum(-1)


class QHead(nn.Module):
    """Q(s, a): the action goes through linear+ReLU before concatenation with the state vector."""

    def __init__(
        self,
        in_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (256,),
        action_embed: int = 64,
        cond_dim: int = 0,
    ) -> None:
        super().__init__()
        self.act = Embedding(act_dim, action_embed)
        self.cond = Embedding(cond_dim, action_embed) if cond_dim else None
        d = in_dim + action_embed * (2 if cond_dim else 1)
        self.net = _mlp(d, hidden, 1)

    def forward(self, s: torch.Tensor, a: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        parts = [s, self.act(a)]
        if self.cond is not None:
            parts.append(self.cond(cond))
        return self.net(torch.cat(parts, dim=1)).squeeze(-1)


class TwinQ(nn.Module):
    """Two independent Q heads on a shared state vector; the SAC target uses their minimum."""

    def __init__(self, make_head) -> None:  # noqa: ANN001 - a factory returning a head
        super().__init__()
        self.q1, self.q2 = make_head(), make_head()

    def forward(self, *args: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(*args), self.q2(*args)


class TerminationHead(QHead):
    """beta(s, a) in [0, 1]: the Q architecture followed by a sigmoid. ``forward`` returns logits."""

    def prob(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self(s, a))


class DiscreteQHead(nn.Module):
    """Q(s, .) for every discrete action at once (an MLP on the state vector and the embedded ``cond``)."""

    def __init__(self, in_dim: int, n_actions: int, hidden: Sequence[int] = (256,), cond_dim: int = 0) -> None:
        super().__init__()
        self.cond = Embedding(cond_dim) if cond_dim else None
        d = in_dim + (self.cond.out_dim if self.cond else 0)
        self.net = _mlp(d, hidden, n_actions)

    def forward(self, s: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        if self.cond is not None:
            s = torch.cat([s, self.cond(cond)], dim=1)
        return self.net(s)


class CategoricalPolicy(DiscreteQHead):
    """Discrete policy: a softmax over the |A| outputs (discrete SAC, Christodoulou 2019)."""

    def forward(self, s: torch.Tensor, cond: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (probs, log_probs), each (B, |A|)."""
        logp = F.log_softmax(super().forward(s, cond), dim=-1)
        return logp.exp(), logp


class DiscreteTerminationHead(DiscreteQHead):
    """beta(s, a) for every discrete action (logits); sigmoid gives the probabilities."""
