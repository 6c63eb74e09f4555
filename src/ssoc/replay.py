"""Replay buffer with frames stored once, tail storage and proportional prioritized replay.

:class:`ReplayBuffer` stores transitions ``(s_t, a_t, r_t, s_{t+1}, terminated, truncated, extras)`` in a
ring of ``capacity`` slots and samples :class:`Batch` es of numpy arrays.

Observations
------------
The observation space is a ``Box`` or a ``Dict`` of ``Box`` es; each entry is stored one of two ways:

- **stacked frames** (a ``uint8`` ``Box`` of shape ``(k, H, W, C)``, as produced by
  :class:`ssoc.envs.wrappers.FrameStack`) go to a per-entry *frame ring*: a ``uint8`` array of
  ``frame_capacity`` single frames ``(H, W, C)`` written in order and addressed by a global (never
  wrapping) frame counter. A transition slot records, for ``s_t`` and for ``s_{t+1}``, the counter of
  the stack's newest frame and how many older frames of the stack precede it contiguously in the ring
  (``back <= k-1``). The stack is rebuilt as ``ring[newest - min(k-1-j, back)]`` for ``j = 0..k-1``
  (oldest first): positions older than ``back`` repeat the oldest stored frame, which is exactly
  FrameStack's reset padding.

  Writing is content-checked, so a sampled stack is always **bit-identical to the array passed to**
  :meth:`ReplayBuffer.add` and can never mix episodes (FrameStack's stacks never do):

  * ``s_t`` reuses the frames of the previous transition's ``s_{t+1}`` when the previous transition did
    not end the episode and the two arrays are equal (the usual case: one new frame per step). Otherwise
    (first transition of an episode, a gap because the agent stores only some steps, as SSOC's
    Algorithm 1 does, or the first committed transition of a tail) the stack is written whole, minus its
    leading repeats: a reset stack ``[f0, f0, ..., f0]`` costs one frame, and a stack at episode step
    ``t < k-1`` costs ``t+1`` frames. These are the "context" frames of a segment.
  * ``s_{t+1}`` costs one frame (its newest) when ``s_{t+1}[:-1] == s_t[1:]``, which FrameStack
    guarantees within an episode, including the terminal / truncated step; otherwise it is written whole.

  So an episode of ``T`` transitions costs ``T + 1`` frames (the last one is the final ``s_T``) plus its
  context, instead of ``2 k T`` for naive storage. A transition stays sampleable while the transition
  ring holds it *and* the frame ring still holds the oldest frame of its ``s_t`` stack (the oldest frame
  it needs at all). Both rings are FIFO and that oldest frame never decreases in insertion order, so the
  sampleable transitions are always the newest ``len(buffer)`` ones. ``frame_capacity`` defaults to
  ``capacity + max(capacity // 4, ceil(capacity * k / tail)) + 2k`` (``k``: largest stack). That holds
  ``capacity`` transitions while they cost at most 1.25 frames each on average (episodes of 4 or more
  steps), or ``1 + k / tail`` in tail mode (a full tail of ``tail`` transitions costs at most
  ``tail + k`` frames); with many shorter episodes or gaps the frame ring, not the transition ring,
  bounds ``len(buffer)``. Pass ``frame_capacity`` to trade memory for that margin.

- **everything else** (vector ``Box`` es of any dtype, e.g. ``"instruction"`` / ``"goal"``) is stored per
  transition, as ``obs`` and ``next_obs`` arrays.

Actions are ``Box`` (stored as ``float32`` of the space's shape) or ``Discrete`` (``int64``). ``extras``
are named ``float32`` columns (SSOC's ``r_beta``, the environment reward, ...) created on the first
:meth:`ReplayBuffer.add`; every later add must give the same names.

Tail storage
------------
With ``tail=N`` (River Raid: "we store only the last 25 time steps") transitions are staged (copied) in a
``deque(maxlen=N)`` and only committed to the rings when a transition with ``terminated`` or ``truncated``
arrives, so exactly the last ``min(N, episode length)`` transitions of every episode are stored. The first
committed one is a new segment, so the ``k-1`` older frames its stack needs are committed as context
frames and are never sampled as transitions themselves. Staged transitions are not sampleable and not
counted by ``len``; an episode that never ends is never committed.

Prioritized replay
------------------
``prioritized=PERConfig(...)`` enables proportional prioritized replay (Schaul et al., 2015,
arXiv:1511.05952): ``P(i) = p_i^alpha / sum_j p_j^alpha``. New transitions get the largest priority set so
far (initially 1); :meth:`ReplayBuffer.update_priorities` sets ``p_i = |td_i| + eps``. A batch is drawn
stratified: the total mass is cut into ``batch_size`` equal segments and one index is drawn uniformly
within each. Importance weights are ``w_i = (N P(i))^-beta / max_j w_j`` with the maximum over **all
sampleable transitions of the buffer** (i.e. from the smallest probability, kept in a min tree, as in
Schaul et al.'s Algorithm 1 and OpenAI Baselines), not over the batch, so ``w_i = (p_i / p_min)^(-alpha
beta)`` and ``0 < w_i <= 1``. ``beta`` grows linearly from ``beta0`` to 1 over ``beta_steps`` calls of
:meth:`ReplayBuffer.sample` (the count is saved in :meth:`ReplayBuffer.state_dict`). A state loaded into a
buffer with another ``beta_steps`` (a run resumed with a new budget) continues from the beta it had reached,
linearly to 1 at the new ``beta_steps``, so beta never jumps. Slots that are not sampleable (never written,
or evicted) have priority 0 and are never drawn.

The sum tree and min tree (:class:`SumTree`, :class:`MinTree`) are implemented here in numpy with
vectorised batch search and update (``O(log n)`` per element). No maintained package offers just the
trees on top of numpy: the maintained implementations are parts of larger libraries with their own buffer
and dependency stack (TorchRL + tensordict, Ray RLlib, cpprb as a compiled whole-buffer package), and the
trees here are about 100 lines.

Saving
------
:meth:`ReplayBuffer.state_dict` returns nested dicts / lists of ``torch.Tensor`` s (copies of the numpy
arrays), Python scalars and strings only, so it round-trips through ``torch.save`` /
``torch.load(..., weights_only=True)``; the generator state is ``rng.bit_generator.state`` (a dict of
ints and strings, which the weights-only unpickler accepts). :meth:`ReplayBuffer.load_state_dict` restores
contents, counters, PER trees, staged tail transitions and the generator exactly, so a restored buffer
gives the same batches as the original would have.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces

__all__ = ["Batch", "MinTree", "PERConfig", "ReplayBuffer", "SumTree"]

_STATE_VERSION = 1
_BOX_KEY = "obs"  # internal key of a non-Dict observation


# --------------------------------------------------------------------------------------------------------
# Public data types
# --------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PERConfig:
    """Proportional prioritized replay settings (Schaul et al., 2015).

    Args:
        alpha: priority exponent (0 = uniform sampling).
        beta0: initial importance-sampling exponent, annealed linearly to 1.
        beta_steps: number of :meth:`ReplayBuffer.sample` calls over which beta reaches 1 (the only setting
            a loaded state may differ in; see the module docstring).
        eps: added to ``|td error|`` so that no transition gets probability 0.
    """

    alpha: float = 0.6
    beta0: float = 0.4
    beta_steps: int = 100_000
    eps: float = 1e-6

    def __post_init__(self) -> None:
        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"PERConfig.alpha must be finite and >= 0, got {self.alpha}")
        if not 0.0 <= self.beta0 <= 1.0:
            raise ValueError(f"PERConfig.beta0 must be in [0, 1], got {self.beta0}")
        if int(self.beta_steps) != self.beta_steps or self.beta_steps < 1:
            raise ValueError(f"PERConfig.beta_steps must be a positive integer, got {self.beta_steps}")
        if not (math.isfinite(self.eps) and self.eps > 0):
            raise ValueError(f"PERConfig.eps must be finite and > 0, got {self.eps}")


@dataclass(frozen=True)
class Batch:
    """A sampled minibatch; every field is a numpy array with leading dimension ``B``.

    Attributes:
        obs: ``s_t``; a dict of arrays (same keys as the ``Dict`` space) or an array. Stacked frames have
            shape ``(B, k, H, W, C)`` ``uint8``; other entries keep their space's shape and dtype.
        action: ``(B, *shape)`` ``float32`` for ``Box`` actions, ``(B,)`` ``int64`` for ``Discrete``.
        reward: ``(B,)`` ``float32``.
        next_obs: ``s_{t+1}``, laid out like ``obs``.
        terminated: ``(B,)`` ``float32`` in {0, 1}.
        truncated: ``(B,)`` ``float32`` in {0, 1}.
        extras: ``{name: (B,) float32}``.
        indices: ``(B,)`` ``int64`` slots, to pass back to :meth:`ReplayBuffer.update_priorities`.
        weights: ``(B,)`` ``float32`` importance weights (all ones without prioritized replay).
    """

    obs: np.ndarray | dict[str, np.ndarray]
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray | dict[str, np.ndarray]
    terminated: np.ndarray
    truncated: np.ndarray
    extras: dict[str, np.ndarray]
    indices: np.ndarray
    weights: np.ndarray

    def __len__(self) -> int:
        return int(self.reward.shape[0])


# --------------------------------------------------------------------------------------------------------
# Segment trees
# --------------------------------------------------------------------------------------------------------


class _SegmentTree:
    """Complete binary tree over ``capacity`` leaves (padded to a power of two) combining with ``_op``."""

    _neutral: float = 0.0

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"tree capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self._size = 1 << (self.capacity - 1).bit_length()
        self._tree = np.full(2 * self._size, self._neutral, dtype=np.float64)

    @staticmethod
    def _op(a: Any, b: Any) -> Any:
        raise NotImplementedError

    def _check_indices(self, indices: np.ndarray) -> np.ndarray:
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        if indices.size and (indices.min() < 0 or indices.max() >= self.capacity):
            raise ValueError(f"tree indices must be in [0, {self.capacity}), got {indices}")
        return indices

    def __getitem__(self, indices: int | np.ndarray) -> float | np.ndarray:
        if np.ndim(indices) == 0:
            return float(self._tree[self._check_indices(np.asarray(indices))[0] + self._size])
        return self._tree[self._check_indices(indices) + self._size]

    def update(self, indices: int | np.ndarray, values: float | np.ndarray) -> None:
        """Set leaves ``indices`` to ``values`` (for repeated indices the last value wins)."""
        idx = self._check_indices(np.asarray(indices))
        vals = np.broadcast_to(np.asarray(values, dtype=np.float64).reshape(-1), idx.shape)
        tree = self._tree
        if idx.size == 1:  # fast path for add(): a plain Python walk to the root
            i = int(idx[0]) + self._size
            tree[i] = float(vals[0])
            i >>= 1
            while i:
                tree[i] = self._op(tree[2 * i], tree[2 * i + 1])
                i >>= 1
            return
        if idx.size == 0:
            return
        # keep the last occurrence of each index, then recompute the ancestors level by level
        rev_unique, rev_pos = np.unique(idx[::-1], return_index=True)
        tree[rev_unique + self._size] = vals[::-1][rev_pos]
        nodes = (rev_unique + self._size) >> 1
        while nodes[0] >= 1:
            nodes = np.unique(nodes)
            tree[nodes] = self._op(tree[2 * nodes], tree[2 * nodes + 1])
            nodes >>= 1

    @property
    def values(self) -> np.ndarray:
        """Copy of the ``capacity`` leaf values."""
        return self._tree[self._size : self._size + self.capacity].copy()


class SumTree(_SegmentTree):
    """Sum tree over non-negative leaves with vectorised prefix-sum search."""

    _neutral = 0.0

    @staticmethod
    def _op(a: Any, b: Any) -> Any:
        return a + b

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._tree[1])

    def find_prefixsum(self, values: np.ndarray) -> np.ndarray:
        """For each ``v`` return the leaf ``i`` with ``sum(leaves[:i]) <= v < sum(leaves[:i+1])``.

        Never returns a zero leaf when ``total > 0``: a search that rounding (or ``v >= total``) would send
        into an all-zero right subtree goes left instead, ending on the last positive leaf.
        """
        if not self.total > 0:
            raise ValueError("cannot search a sum tree whose total is 0")
        v = np.array(values, dtype=np.float64).reshape(-1)
        if v.size == 0:
            return np.zeros(0, dtype=np.int64)
        node = np.ones(v.shape, dtype=np.int64)
        tree = self._tree
        while self._size > 1 and node[0] < self._size:  # all searches are at the same depth
            left = 2 * node
            left_sum = tree[left]
            go_right = (v >= left_sum) & (tree[left + 1] > 0)
            v = np.where(go_right, v - left_sum, v)
            node = left + go_right
        return node - self._size


class MinTree(_SegmentTree):
    """Min tree; unset leaves are ``+inf``."""

    _neutral = math.inf

    @staticmethod
    def _op(a: Any, b: Any) -> Any:
        return np.minimum(a, b) if isinstance(a, np.ndarray) else min(a, b)

    @property
    def min(self) -> float:
        """Smallest leaf (``inf`` when all are unset)."""
        return float(self._tree[1])


# --------------------------------------------------------------------------------------------------------
# Storage internals
# --------------------------------------------------------------------------------------------------------


class _Transition(NamedTuple):
    obs: dict[str, np.ndarray]
    action: np.ndarray
    reward: float
    next_obs: dict[str, np.ndarray]
    terminated: bool
    truncated: bool
    extras: dict[str, float] | None


def _is_frame_space(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Box) and space.dtype == np.uint8 and len(space.shape) == 4


def _leading_repeats(stack: np.ndarray) -> int:
    """Number of frames after ``stack[0]`` that equal it, before the first different one."""
    k = stack.shape[0]
    if k == 1:
        return 0
    same = (stack[1:] == stack[0]).reshape(k - 1, -1).all(axis=1)
    return int(k - 1) if same.all() else int(np.argmin(same))


class _FrameStore:
    """Frame ring of one stacked-image entry plus its per-transition indices (see the module docstring)."""

    def __init__(self, shape: tuple[int, ...], capacity: int, frame_capacity: int) -> None:
        self.k = int(shape[0])
        self.frame_shape = tuple(int(s) for s in shape[1:])
        self.frame_capacity = int(frame_capacity)
        self.frames = np.zeros((self.frame_capacity, *self.frame_shape), dtype=np.uint8)
        self.written = 0  # frames ever written; frame n lives at ring slot n % frame_capacity
        self.obs_frame = np.zeros(capacity, dtype=np.int64)
        self.obs_back = np.zeros(capacity, dtype=np.int16)
        self.next_frame = np.zeros(capacity, dtype=np.int64)
        self.next_back = np.zeros(capacity, dtype=np.int16)
        self.last_next: np.ndarray | None = None  # the previous transition's s_{t+1} and where it lives
        self.last_next_frame = 0
        self.last_next_back = 0

    def _write(self, frames: np.ndarray) -> int:
        n = frames.shape[0]
        start = self.written % self.frame_capacity
        end = start + n
        if end <= self.frame_capacity:
            self.frames[start:end] = frames
        else:
            split = self.frame_capacity - start
            self.frames[start:] = frames[:split]
            self.frames[: end - self.frame_capacity] = frames[split:]
        self.written += n
        return self.written - 1

    def _write_stack(self, stack: np.ndarray) -> tuple[int, int]:
        skip = _leading_repeats(stack)
        return self._write(stack[skip:]), self.k - 1 - skip

    def put(self, slot: int, obs: np.ndarray, next_obs: np.ndarray, continues: bool) -> None:
        """Write the frames of ``(obs, next_obs)`` not already in the ring and record them at ``slot``."""
        if continues and self.last_next is not None and np.array_equal(obs, self.last_next):
            obs_frame, obs_back = self.last_next_frame, self.last_next_back
        else:
            obs_frame, obs_back = self._write_stack(obs)
        if np.array_equal(next_obs[:-1], obs[1:]):
            next_frame, next_back = self._write(next_obs[-1:]), min(obs_back + 1, self.k - 1)
        else:
            next_frame, next_back = self._write_stack(next_obs)
        self.obs_frame[slot], self.obs_back[slot] = obs_frame, obs_back
        self.next_frame[slot], self.next_back[slot] = next_frame, next_back
        self.last_next = np.array(next_obs, copy=True)
        self.last_next_frame, self.last_next_back = next_frame, next_back

    def valid(self, slot: int) -> bool:
        """Whether the oldest frame the transition at ``slot`` needs is still in the ring."""
        oldest = int(self.obs_frame[slot]) - int(self.obs_back[slot])
        return oldest >= self.written - self.frame_capacity

    def _gather(self, newest: np.ndarray, back: np.ndarray) -> np.ndarray:
        offsets = np.minimum(np.arange(self.k - 1, -1, -1, dtype=np.int64)[None, :], back[:, None])
        return self.frames[(newest[:, None] - offsets) % self.frame_capacity]

    def gather(self, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        obs = self._gather(self.obs_frame[slots], self.obs_back[slots].astype(np.int64))
        nxt = self._gather(self.next_frame[slots], self.next_back[slots].astype(np.int64))
        return obs, nxt

    @property
    def nbytes(self) -> int:
        arrays = (self.frames, self.obs_frame, self.obs_back, self.next_frame, self.next_back)
        return int(sum(a.nbytes for a in arrays))

    def state_dict(self) -> dict[str, Any]:
        return {
            "frames": torch.from_numpy(self.frames.copy()),
            "written": int(self.written),
            "obs_frame": torch.from_numpy(self.obs_frame.copy()),
            "obs_back": torch.from_numpy(self.obs_back.copy()),
            "next_frame": torch.from_numpy(self.next_frame.copy()),
            "next_back": torch.from_numpy(self.next_back.copy()),
            "last_next": None if self.last_next is None else torch.from_numpy(self.last_next.copy()),
            "last_next_frame": int(self.last_next_frame),
            "last_next_back": int(self.last_next_back),
        }

    def load_state_dict(self, sd: Mapping[str, Any], name: str) -> None:
        for attr in ("frames", "obs_frame", "obs_back", "next_frame", "next_back"):
            _copy_into(getattr(self, attr), sd[attr], f"frames[{name!r}].{attr}")
        self.written = int(sd["written"])
        last = sd["last_next"]
        self.last_next = None if last is None else _to_numpy(last).copy()
        self.last_next_frame = int(sd["last_next_frame"])
        self.last_next_back = int(sd["last_next_back"])


def _to_numpy(t: Any) -> np.ndarray:
    return t.detach().cpu().numpy() if isinstance(t, torch.Tensor) else np.asarray(t)


def _copy_into(dst: np.ndarray, src: Any, what: str) -> None:
    arr = _to_numpy(src)
    if arr.shape != dst.shape or arr.dtype != dst.dtype:
        raise ValueError(f"state_dict {what}: expected {dst.dtype}{dst.shape}, got {arr.dtype}{arr.shape}")
    np.copyto(dst, arr)


def _t(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.array(a, copy=True))


# --------------------------------------------------------------------------------------------------------
# The buffer
# --------------------------------------------------------------------------------------------------------


class ReplayBuffer:
    """Ring replay buffer; see the module docstring for the storage layout.

    Args:
        observation_space: ``Box`` or ``Dict`` of ``Box`` es. ``uint8`` ``Box`` es of shape ``(k, H, W, C)``
            are stacked frames and stored frame by frame.
        action_space: ``Box`` or ``Discrete``.
        capacity: maximum number of stored transitions.
        tail: if given, commit only the last ``tail`` transitions of every episode (at its end).
        prioritized: enable proportional prioritized replay with these settings.
        seed: seed of the buffer's own ``np.random.Generator``.
        frame_capacity: frames per frame ring (default: see the module docstring); must be ``>= 2k``.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        capacity: int,
        *,
        tail: int | None = None,
        prioritized: PERConfig | None = None,
        seed: int | None = None,
        frame_capacity: int | None = None,
    ) -> None:
        if isinstance(capacity, bool) or int(capacity) != capacity or capacity < 1:
            raise ValueError(f"capacity must be a positive integer, got {capacity!r}")
        if tail is not None and (isinstance(tail, bool) or int(tail) != tail or tail < 1):
            raise ValueError(f"tail must be None or a positive integer, got {tail!r}")
        if prioritized is not None and not isinstance(prioritized, PERConfig):
            raise ValueError(f"prioritized must be a PERConfig or None, got {type(prioritized).__name__}")
        self.observation_space = observation_space
        self.action_space = action_space
        self.capacity = int(capacity)
        self.tail = None if tail is None else int(tail)
        self.per = prioritized

        # observation layout
        if isinstance(observation_space, spaces.Dict):
            self._is_dict = True
            entries = dict(observation_space.spaces)
        elif isinstance(observation_space, spaces.Box):
            self._is_dict = False
            entries = {_BOX_KEY: observation_space}
        else:
            raise ValueError(f"observation_space must be a Box or a Dict of Boxes, got {observation_space}")
        for name, space in entries.items():
            if not isinstance(space, spaces.Box):
                raise ValueError(f"observation entry {name!r} must be a Box, got {space}")
        self._obs_spaces: dict[str, spaces.Box] = entries
        self._frame_keys = [n for n, s in entries.items() if _is_frame_space(s)]
        self._vector_keys = [n for n, s in entries.items() if not _is_frame_space(s)]

        k_max = max((entries[n].shape[0] for n in self._frame_keys), default=1)
        if frame_capacity is None:
            extra = self.capacity // 4
            if self.tail is not None:
                extra = max(extra, math.ceil(self.capacity * k_max / self.tail))
            frame_capacity = self.capacity + extra + 2 * k_max
        if isinstance(frame_capacity, bool) or int(frame_capacity) != frame_capacity:
            raise ValueError(f"frame_capacity must be an integer, got {frame_capacity!r}")
        if frame_capacity < 2 * k_max:
            raise ValueError(f"frame_capacity must be >= 2k = {2 * k_max}, got {frame_capacity}")
        self.frame_capacity = int(frame_capacity)
        self._frames = {n: _FrameStore(entries[n].shape, self.capacity, self.frame_capacity) for n in self._frame_keys}
        self._vec_obs = {n: np.zeros((self.capacity, *entries[n].shape), entries[n].dtype) for n in self._vector_keys}
        self._vec_next = {n: np.zeros_like(a) for n, a in self._vec_obs.items()}

        # actions
        if isinstance(action_space, spaces.Discrete):
            self._discrete = True
            self._action_shape: tuple[int, ...] = ()
            self._actions = np.zeros(self.capacity, dtype=np.int64)
        elif isinstance(action_space, spaces.Box):
            self._discrete = False
            self._action_shape = tuple(action_space.shape)
            self._actions = np.zeros((self.capacity, *self._action_shape), dtype=np.float32)
        else:
            raise ValueError(f"action_space must be a Box or Discrete, got {action_space}")

        self._rewards = np.zeros(self.capacity, dtype=np.float32)
        self._terminated = np.zeros(self.capacity, dtype=np.float32)
        self._truncated = np.zeros(self.capacity, dtype=np.float32)
        self._extras: dict[str, np.ndarray] | None = None  # columns, created on the first commit
        self._extras_names: list[str] | None = None  # fixed by the first add

        self._written = 0  # transitions ever committed; transition n lives at slot n % capacity
        self._start = 0  # first sampleable transition (all of [_start, _written) are sampleable)
        self._prev_done = True  # the last committed transition ended an episode (or none yet)
        self._staged: deque[_Transition] | None = deque(maxlen=self.tail) if self.tail is not None else None

        self._rng = np.random.default_rng(seed)
        if self.per is not None:
            self._sum = SumTree(self.capacity)
            self._min = MinTree(self.capacity)
            self._max_priority = 1.0
            self._sample_calls = 0
            self._beta_anchor = (0, float(self.per.beta0))  # (sample calls, beta) the linear schedule starts at

    # ---------------------------------------------------------------------------------------------- info

    def __len__(self) -> int:
        """Number of sampleable transitions: committed and not evicted (staged tail ones excluded)."""
        return self._written - self._start

    @property
    def num_staged(self) -> int:
        """Transitions of the current episode waiting to be committed (``tail`` mode only)."""
        return 0 if self._staged is None else len(self._staged)

    @property
    def beta(self) -> float:
        """Importance-sampling exponent the next :meth:`sample` call uses (prioritized mode only)."""
        if self.per is None:
            raise AttributeError("beta is only defined for prioritized buffers")
        return self._beta_at(self._sample_calls, self.per.beta_steps, self._beta_anchor)

    @staticmethod
    def _beta_at(calls: int, beta_steps: int, anchor: tuple[int, float]) -> float:
        """Linear from ``anchor`` = (calls0, beta_0) to 1 at ``beta_steps`` calls, then 1."""
        calls0, beta0 = anchor
        if beta_steps <= calls0:
            return 1.0
        frac = min(1.0, (calls - calls0) / (beta_steps - calls0))
        return beta0 + (1.0 - beta0) * frac

    @property
    def nbytes(self) -> int:
        """Bytes held by the storage arrays (frame rings, per-transition columns, trees)."""
        total = sum(f.nbytes for f in self._frames.values())
        total += sum(a.nbytes for a in self._vec_obs.values()) + sum(a.nbytes for a in self._vec_next.values())
        total += self._actions.nbytes + self._rewards.nbytes + self._terminated.nbytes + self._truncated.nbytes
        total += sum(a.nbytes for a in (self._extras or {}).values())
        if self.per is not None:
            total += self._sum._tree.nbytes + self._min._tree.nbytes
        return int(total)

    @property
    def frame_nbytes(self) -> int:
        """Bytes of the frame rings alone."""
        return int(sum(f.frames.nbytes for f in self._frames.values()))

    # ----------------------------------------------------------------------------------------------- add

    def _as_entries(self, obs: Any, what: str, copy: bool) -> dict[str, np.ndarray]:
        if self._is_dict:
            if not isinstance(obs, Mapping):
                raise ValueError(f"{what} must be a mapping with keys {list(self._obs_spaces)}, got {type(obs)}")
            if set(obs.keys()) != set(self._obs_spaces):
                raise ValueError(f"{what} has keys {sorted(obs.keys())}, expected {sorted(self._obs_spaces)}")
            raw = {n: obs[n] for n in self._obs_spaces}
        else:
            raw = {_BOX_KEY: obs}
        out = {}
        for name, value in raw.items():
            space = self._obs_spaces[name]
            arr = np.array(value, dtype=space.dtype, copy=True) if copy else np.asarray(value, dtype=space.dtype)
            if arr.shape != space.shape:
                label = what if not self._is_dict else f"{what}[{name!r}]"
                raise ValueError(f"{label} has shape {arr.shape}, expected {space.shape}")
            out[name] = arr
        return out

    def _as_action(self, action: Any) -> np.ndarray:
        if self._discrete:
            arr = np.asarray(action)
            if arr.size != 1 or arr.ndim > 1:
                raise ValueError(f"a Discrete action must be a scalar, got shape {arr.shape}")
            value = arr.reshape(()).item()
            if not float(value).is_integer():
                raise ValueError(f"a Discrete action must be an integer, got {value!r}")
            space = self.action_space
            assert isinstance(space, spaces.Discrete)
            if not int(space.start) <= int(value) < int(space.start) + int(space.n):
                raise ValueError(f"action {value} is outside {space}")
            return np.asarray(int(value), dtype=np.int64)
        arr = np.array(action, dtype=np.float32, copy=True)
        if arr.shape != self._action_shape:
            raise ValueError(f"action has shape {arr.shape}, expected {self._action_shape}")
        return arr

    def _as_extras(self, extras: Mapping[str, float] | None) -> dict[str, float] | None:
        given = [] if extras is None else list(extras)
        if self._extras_names is None:  # the first add fixes the names
            self._extras_names = given
        elif set(given) != set(self._extras_names):
            raise ValueError(f"extras keys {sorted(given)} differ from the first add's {sorted(self._extras_names)}")
        if not given:
            return None
        out = {}
        for name in self._extras_names:
            value = extras[name]  # type: ignore[index]
            if np.ndim(value) != 0:
                raise ValueError(f"extras[{name!r}] must be a scalar, got shape {np.shape(value)}")
            out[name] = float(value)
        return out

    def add(
        self,
        obs: Any,
        action: Any,
        reward: float,
        next_obs: Any,
        terminated: bool,
        truncated: bool,
        extras: Mapping[str, float] | None = None,
    ) -> None:
        """Add one transition ``(s_t, a_t, r_t, s_{t+1})``.

        Args:
            obs: ``s_t`` as the agent saw it (stacked by FrameStack); a dict for ``Dict`` spaces.
            action: ``a_t``.
            reward: ``r_t``.
            next_obs: ``s_{t+1}`` as returned by ``env.step`` (also on the last step of an episode).
            terminated: ``s_{t+1}`` is terminal.
            truncated: the episode was cut after this step (time limit, ...).
            extras: named scalar columns; the same names on every add.
        """
        if np.ndim(reward) != 0:
            raise ValueError(f"reward must be a scalar, got shape {np.shape(reward)}")
        staged = self._staged is not None
        tr = _Transition(
            obs=self._as_entries(obs, "obs", copy=staged),
            action=self._as_action(action),
            reward=float(reward),
            next_obs=self._as_entries(next_obs, "next_obs", copy=staged),
            terminated=bool(terminated),
            truncated=bool(truncated),
            extras=self._as_extras(extras),
        )
        if self._staged is None:
            self._commit(tr)
            return
        self._staged.append(tr)
        if tr.terminated or tr.truncated:
            while self._staged:
                self._commit(self._staged.popleft())

    def end_episode(self) -> None:
        """The episode ended without a terminal transition reaching this buffer (e.g. under another policy, as
        when an SSOC option's episode ends while a frozen option acts): commit the staged tail transitions
        (``tail`` mode), which are the last ones of this episode, and mark the episode boundary."""
        if self._staged is not None:
            while self._staged:
                self._commit(self._staged.popleft())
        self._prev_done = True

    def _slot_valid(self, slot: int) -> bool:
        return all(store.valid(slot) for store in self._frames.values())

    def _commit(self, tr: _Transition) -> None:
        slot = self._written % self.capacity
        for name, store in self._frames.items():
            store.put(slot, tr.obs[name], tr.next_obs[name], continues=not self._prev_done)
        # evict: the transition previously at `slot` and every one whose frames were overwritten
        lowest = self._written + 1 - self.capacity
        while self._start < self._written and (
            self._start < lowest or not self._slot_valid(self._start % self.capacity)
        ):
            if self.per is not None:
                self._sum.update(self._start % self.capacity, 0.0)
                self._min.update(self._start % self.capacity, math.inf)
            self._start += 1
        for name in self._vector_keys:
            self._vec_obs[name][slot] = tr.obs[name]
            self._vec_next[name][slot] = tr.next_obs[name]
        self._actions[slot] = tr.action
        self._rewards[slot] = tr.reward
        self._terminated[slot] = float(tr.terminated)
        self._truncated[slot] = float(tr.truncated)
        if tr.extras is not None:
            if self._extras is None:
                self._extras = {n: np.zeros(self.capacity, dtype=np.float32) for n in tr.extras}
            for name, value in tr.extras.items():
                self._extras[name][slot] = value
        if self.per is not None:
            p = self._max_priority**self.per.alpha
            self._sum.update(slot, p)
            self._min.update(slot, p)
        self._written += 1
        self._prev_done = tr.terminated or tr.truncated

    # -------------------------------------------------------------------------------------------- sample

    def sample(self, batch_size: int) -> Batch:
        """Sample ``batch_size`` sampleable transitions (with replacement; stratified when prioritized)."""
        if isinstance(batch_size, bool) or int(batch_size) != batch_size or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        batch_size = int(batch_size)
        if batch_size > len(self):
            raise ValueError(f"batch_size {batch_size} is larger than the buffer ({len(self)} transitions)")
        if self.per is None:
            slots = self._rng.integers(self._start, self._written, size=batch_size) % self.capacity
            weights = np.ones(batch_size, dtype=np.float32)
        else:
            beta = self.beta
            total = self._sum.total
            u = (np.arange(batch_size) + self._rng.random(batch_size)) * (total / batch_size)
            slots = self._sum.find_prefixsum(u)
            p = self._sum[slots]
            weights = np.power(p / self._min.min, -beta).astype(np.float32)
            self._sample_calls += 1
        return self._gather(slots.astype(np.int64), weights)

    def get(self, positions: np.ndarray) -> Batch:
        """The stored transitions at these ``positions`` (0 = the oldest sampleable one, ``len(self) - 1`` the
        newest), e.g. for a sampler of one's own (SSOC's balanced batches of a labelled buffer D)."""
        positions = np.asarray(positions, dtype=np.int64)
        if positions.size and (positions.min() < 0 or positions.max() >= len(self)):
            raise IndexError(f"positions must lie in [0, {len(self)}), got {positions.min()}..{positions.max()}")
        return self._gather((self._start + positions) % self.capacity)

    def _gather(self, slots: np.ndarray, weights: np.ndarray | None = None) -> Batch:
        obs: dict[str, np.ndarray] = {}
        nxt: dict[str, np.ndarray] = {}
        for name in self._obs_spaces:
            if name in self._frames:
                obs[name], nxt[name] = self._frames[name].gather(slots)
            else:
                obs[name], nxt[name] = self._vec_obs[name][slots], self._vec_next[name][slots]
        extras = {} if self._extras is None else {n: a[slots] for n, a in self._extras.items()}
        return Batch(
            obs=obs if self._is_dict else obs[_BOX_KEY],
            action=self._actions[slots],
            reward=self._rewards[slots],
            next_obs=nxt if self._is_dict else nxt[_BOX_KEY],
            terminated=self._terminated[slots],
            truncated=self._truncated[slots],
            extras=extras,
            indices=slots,
            weights=np.ones(slots.shape[0], dtype=np.float32) if weights is None else weights,
        )

    # -------------------------------------------------------------------------------------- priorities

    def _sampleable_slots(self, slots: np.ndarray) -> np.ndarray:
        """Mask of the slots that currently hold a sampleable transition."""
        last = self._written - 1
        newest = last - ((last - slots) % self.capacity)  # newest transition number stored at each slot
        return (newest >= self._start) & (newest <= last)

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """Set ``p_i = |td_i| + eps`` for the sampled ``indices`` (``Batch.indices``).

        Slots that have been evicted since they were sampled are skipped (their priority stays 0); a slot
        that was overwritten by a newer transition takes the given priority, as in Schaul et al. For
        repeated indices the last error wins.
        """
        if self.per is None:
            raise RuntimeError("update_priorities needs a buffer created with prioritized=PERConfig(...)")
        idx = np.asarray(indices)
        td = np.asarray(td_errors, dtype=np.float64)
        if idx.ndim != 1 or td.shape != idx.shape:
            raise ValueError(f"indices and td_errors must be 1-D of equal length, got {idx.shape} and {td.shape}")
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"indices must be integers, got dtype {idx.dtype}")
        idx = idx.astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= self.capacity):
            raise ValueError(f"indices must be in [0, {self.capacity})")
        if not np.all(np.isfinite(td)):
            raise ValueError("td_errors must be finite")
        keep = self._sampleable_slots(idx)
        if not keep.any():
            return
        idx, priority = idx[keep], np.abs(td[keep]) + self.per.eps
        self._max_priority = max(self._max_priority, float(priority.max()))
        scaled = priority**self.per.alpha
        self._sum.update(idx, scaled)
        self._min.update(idx, scaled)

    def priorities(self) -> np.ndarray:
        """Current ``p_i^alpha`` of every slot (0 for slots that are not sampleable)."""
        if self.per is None:
            raise RuntimeError("priorities need a buffer created with prioritized=PERConfig(...)")
        return self._sum.values

    # ------------------------------------------------------------------------------------- save / load

    def _config(self) -> dict[str, Any]:
        if self._discrete:
            assert isinstance(self.action_space, spaces.Discrete)
            action = ["discrete", int(self.action_space.n), int(self.action_space.start)]
        else:
            action = ["box", list(self._action_shape)]
        per = None
        if self.per is not None:
            per = [
                float(self.per.alpha),
                float(self.per.beta0),
                int(self.per.beta_steps),
                float(self.per.eps),
            ]
        return {
            "capacity": self.capacity,
            "frame_capacity": self.frame_capacity,
            "tail": self.tail,
            "dict": self._is_dict,
            "obs": {n: [list(s.shape), str(s.dtype)] for n, s in self._obs_spaces.items()},
            "action": action,
            "prioritized": per,
        }

    @staticmethod
    def _transition_state(tr: _Transition) -> dict[str, Any]:
        return {
            "obs": {n: _t(a) for n, a in tr.obs.items()},
            "action": _t(tr.action),
            "reward": tr.reward,
            "next_obs": {n: _t(a) for n, a in tr.next_obs.items()},
            "terminated": tr.terminated,
            "truncated": tr.truncated,
            "extras": None if tr.extras is None else dict(tr.extras),
        }

    def state_dict(self) -> dict[str, Any]:
        """Snapshot of the buffer: tensors (copies), Python scalars, strings, lists and dicts only.

        Safe for ``torch.load(path, weights_only=True)``. Keys: ``version``, ``config`` (capacity, frame
        capacity, tail, observation/action layout, PER settings; checked on load), ``written``, ``start``,
        ``prev_done``, ``actions``, ``rewards``, ``terminated``, ``truncated``, ``extras_names``, ``extras``,
        ``vec_obs``, ``vec_next_obs``, ``frames`` (per stacked entry: ring, counter, per-slot indices and
        the last ``s_{t+1}``), ``staged`` (tail transitions not yet committed), ``rng``
        (``bit_generator.state``) and ``per`` (trees, max priority, sample count; ``None`` if uniform).
        """
        sd: dict[str, Any] = {
            "version": _STATE_VERSION,
            "config": self._config(),
            "written": self._written,
            "start": self._start,
            "prev_done": self._prev_done,
            "actions": _t(self._actions),
            "rewards": _t(self._rewards),
            "terminated": _t(self._terminated),
            "truncated": _t(self._truncated),
            "extras_names": None if self._extras_names is None else list(self._extras_names),
            "extras": None if self._extras is None else {n: _t(a) for n, a in self._extras.items()},
            "vec_obs": {n: _t(a) for n, a in self._vec_obs.items()},
            "vec_next_obs": {n: _t(a) for n, a in self._vec_next.items()},
            "frames": {n: store.state_dict() for n, store in self._frames.items()},
            "staged": [] if self._staged is None else [self._transition_state(tr) for tr in self._staged],
            "rng": self._rng.bit_generator.state,
            "per": None,
        }
        if self.per is not None:
            sd["per"] = {
                "sum": _t(self._sum._tree),
                "min": _t(self._min._tree),
                "max_priority": self._max_priority,
                "sample_calls": self._sample_calls,
                "beta_anchor": list(self._beta_anchor),
            }
        return sd

    def load_state_dict(self, state_dict: Mapping[str, Any]) -> None:
        """Restore a :meth:`state_dict` of a buffer built with the same spaces and settings."""
        sd = state_dict
        if sd.get("version") != _STATE_VERSION:
            raise ValueError(f"unsupported replay state_dict version {sd.get('version')!r}")
        config, saved = self._config(), dict(sd["config"])
        saved_beta_steps = None
        if self.per is not None and saved.get("prioritized") is not None:
            saved_per = list(saved["prioritized"])  # [alpha, beta0, beta_steps, eps]
            saved_beta_steps = int(saved_per[2])
            saved["prioritized"] = saved_per[:2] + [int(self.per.beta_steps)] + saved_per[3:]
        if saved != config:
            diff = sorted(k for k in config if saved.get(k) != config[k])
            raise ValueError(f"replay state_dict was saved by a differently configured buffer (differs: {diff})")
        for name, dst in (
            ("actions", self._actions),
            ("rewards", self._rewards),
            ("terminated", self._terminated),
            ("truncated", self._truncated),
        ):
            _copy_into(dst, sd[name], name)
        for name in self._vector_keys:
            _copy_into(self._vec_obs[name], sd["vec_obs"][name], f"vec_obs[{name!r}]")
            _copy_into(self._vec_next[name], sd["vec_next_obs"][name], f"vec_next_obs[{name!r}]")
        for name, store in self._frames.items():
            store.load_state_dict(sd["frames"][name], name)
        names = sd["extras_names"]
        self._extras_names = None if names is None else list(names)
        if sd["extras"] is None:
            self._extras = None
        else:
            self._extras = {n: np.zeros(self.capacity, dtype=np.float32) for n in sd["extras"]}
            for n, dst in self._extras.items():
                _copy_into(dst, sd["extras"][n], f"extras[{n!r}]")
        self._written = int(sd["written"])
        self._start = int(sd["start"])
        self._prev_done = bool(sd["prev_done"])
        if self._staged is not None:
            self._staged.clear()
            for tr in sd["staged"]:
                self._staged.append(
                    _Transition(
                        obs={n: _to_numpy(a).copy() for n, a in tr["obs"].items()},
                        action=_to_numpy(tr["action"]).copy(),
                        reward=float(tr["reward"]),
                        next_obs={n: _to_numpy(a).copy() for n, a in tr["next_obs"].items()},
                        terminated=bool(tr["terminated"]),
                        truncated=bool(tr["truncated"]),
                        extras=None if tr["extras"] is None else {n: float(v) for n, v in tr["extras"].items()},
                    )
                )
        self._rng.bit_generator.state = sd["rng"]
        if self.per is not None:
            per = sd["per"]
            _copy_into(self._sum._tree, per["sum"], "per.sum")
            _copy_into(self._min._tree, per["min"], "per.min")
            self._max_priority = float(per["max_priority"])
            self._sample_calls = int(per["sample_calls"])
            calls0, beta_0 = per.get("beta_anchor", (0, self.per.beta0))  # states saved before the key existed
            anchor = (int(calls0), float(beta_0))
            if saved_beta_steps != self.per.beta_steps:  # a new budget: go on from the beta reached so far
                anchor = (self._sample_calls, self._beta_at(self._sample_calls, saved_beta_steps, anchor))
            self._beta_anchor = anchor
