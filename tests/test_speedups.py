"""The encoder speed paths compute what the plain paths compute: frame reuse between s and s' in updates, the acting
cache of frozen encoders, beta on the critic encoder, and acting without autograd graphs."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch

from conftest import full_and_resumed, tiny_config
from ssoc.agents.sac import SACConfig, SACLearner, make_adam
from ssoc.agents.ssoc import SSOCAgent
from ssoc.envs.factory import make_env
from ssoc.nets import EncoderConfig, ImageSequenceEncoder, ObservationEncoder, _weights_key, plain_paths
from ssoc.trainer import Trainer, evaluate

K, H, W = 4, 20, 24
SMALL = EncoderConfig(
    conv_channels=(4, 8, 8), frame_features=8, temporal_layers=2, temporal_channels=8, state_dim=16, extra_embed=4
)
SMALL_RUN = dict(conv_channels=(4, 8, 8), frame_features=8, temporal_layers=2, temporal_channels=8, state_dim=16)


def frames_space(k: int = K) -> gym.spaces.Box:
    return gym.spaces.Box(0, 255, (k, H, W, 1), np.uint8)


def episode_stacks(frames: np.ndarray, k: int = K) -> list[np.ndarray]:
    """FrameStack's stacks over one episode of frames: frame 0 pads the start."""
    return [frames[np.maximum(np.arange(t - k + 1, t + 1), 0)] for t in range(len(frames))]


def random_frames(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, H, W, 1), dtype=np.uint8)


def transitions(k: int = K) -> tuple[torch.Tensor, torch.Tensor]:
    """obs / next_obs of two episodes (reset-padded starts included) plus two samples whose s' does not
    continue s (the fallback)."""
    obs, nxt = [], []
    for seed in (0, 1):
        st = episode_stacks(random_frames(k + 3, seed), k)
        obs += st[:-1]
        nxt += st[1:]
    obs += [random_frames(k, 5), random_frames(k, 6)]
    nxt += [random_frames(k, 7), obs[-1]]  # unrelated, and the same stack again
    return torch.as_tensor(np.stack(obs)), torch.as_tensor(np.stack(nxt))


def count_frames(monkeypatch, enc: ImageSequenceEncoder) -> list[int]:
    """Frames encoded by the 2D CNN, per call (batched, or one frame alone on the cached path)."""
    seen: list[int] = []
    batched, alone = enc.frame_features, enc._one_frame
    monkeypatch.setattr(enc, "frame_features", lambda x: (seen.append(len(x)), batched(x))[1])
    monkeypatch.setattr(enc, "_one_frame", lambda x: (seen.append(len(x)), alone(x))[1])
    return seen


# ------------------------------------------------------------------ frame reuse between s and s'
@pytest.mark.parametrize("k", [1, K])
def test_forward_pair_matches_the_plain_path_values_and_gradients(k):
    space = gym.spaces.Dict({"image": frames_space(k), "goal": gym.spaces.Box(0, 1, (3,), np.float32)})
    enc = ObservationEncoder(space, SMALL)
    o, n = transitions(k)
    goal = torch.rand(len(o), 3)
    obs, next_obs = {"image": o, "goal": goal}, {"image": n, "goal": goal.flip(0)}
    s, s_next = enc.forward_pair(obs, next_obs)
    assert s.requires_grad and not s_next.requires_grad
    s.pow(2).sum().backward()
    grads = [p.grad.clone() for p in enc.parameters()]
    enc.zero_grad()
    with plain_paths():
        s0 = enc(obs)
        with torch.no_grad():
            s_next0 = enc(next_obs)
    s0.pow(2).sum().backward()
    torch.testing.assert_close(s, s0)
    torch.testing.assert_close(s_next, s_next0)
    for g, p in zip(grads, enc.parameters(), strict=True):
        torch.testing.assert_close(g, p.grad)


def test_forward_pair_encodes_the_shared_frames_once(monkeypatch):
    enc = ObservationEncoder(frames_space(), SMALL)
    st = episode_stacks(random_frames(12, 3))
    o, n = torch.as_tensor(np.stack(st[:-1])), torch.as_tensor(np.stack(st[1:]))
    seen = count_frames(monkeypatch, enc.main)
    enc.forward_pair({"image": o}, {"image": n})
    assert sum(seen) == len(o) * (K + 1)  # not 2K per transition
    o2, n2 = transitions()
    seen.clear()
    enc.forward_pair({"image": o2}, {"image": n2})
    assert sum(seen) == len(o2) * (K + 1) + 2 * K  # the two samples that do not overlap are encoded whole


def _sac_batch(space: gym.Space, action_space: gym.Space) -> dict:
    o, n = transitions()
    b = len(o)
    if isinstance(action_space, gym.spaces.Discrete):
        action = torch.randint(0, action_space.n, (b,))
    else:
        action = torch.rand(b, 1) * 2 - 1
    return {"obs": {"image": o}, "next_obs": {"image": n}, "action": action, "reward": torch.rand(b),
            "terminated": (torch.rand(b) < 0.3).float(), "weights": torch.ones(b), "extras": {}}  # fmt: skip


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("discrete", [False, True])
def test_sac_update_with_frame_reuse_matches_the_plain_update(shared, discrete):
    action_space = gym.spaces.Discrete(3) if discrete else gym.spaces.Box(-1, 1, (1,), np.float32)
    torch.manual_seed(0)
    fast = SACLearner(frames_space(), action_space, SACConfig(shared_encoder=shared, hidden=(16,), encoder=SMALL))
    plain = copy.deepcopy(fast)  # its optimizers step its own parameters
    batch = _sac_batch(frames_space(), action_space)
    for i in range(3):
        torch.manual_seed(i)
        m_fast = fast.update(batch)
        torch.manual_seed(i)
        with plain_paths():
            m_plain = plain.update(batch)
        for key in ("critic_loss", "actor_loss", "alpha_loss", "q"):
            assert m_fast[key] == pytest.approx(m_plain[key], rel=1e-5, abs=1e-6), key
    for (name, p), q in zip(fast.state_dict().items(), plain.state_dict().values(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=name)


# ------------------------------------------------------------------ the acting cache
def _plain(enc: ObservationEncoder, stack: np.ndarray) -> torch.Tensor:
    with torch.no_grad(), plain_paths():
        return enc({"image": torch.as_tensor(stack[None])})


def _cached(enc: ObservationEncoder, stack: np.ndarray) -> torch.Tensor:
    with torch.no_grad():
        return enc({"image": torch.as_tensor(stack[None])})


def test_acting_cache_matches_the_plain_path_over_episodes_weight_changes_and_resets(monkeypatch):
    enc = ObservationEncoder(frames_space(), SMALL).requires_grad_(False)
    seen = count_frames(monkeypatch, enc.main)
    ep1, ep2 = episode_stacks(random_frames(15, 10)), episode_stacks(random_frames(8, 11))
    for t, stack in enumerate(ep1):
        seen.clear()
        torch.testing.assert_close(_cached(enc, stack), _plain(enc, stack))
        new = K if t in (7, 10) else 1  # after a weight change every frame again; else the newest (reset: frame 0)
        assert seen == [1] * new + [K]  # each frame alone, then the plain path's K at once
        seen.clear()
        _cached(enc, stack)
        assert seen == []  # the same stack again (an option's beta after its actor): nothing encoded
        if t == 6:
            with torch.no_grad():  # a weight change: in place under autograd, then a new state dict
                enc.main.cnn[0].weight.mul_(1.5)
        if t == 9:
            enc.load_state_dict(ObservationEncoder(frames_space(), SMALL).state_dict())
    for stack in ep2:  # a new episode (reset padding), without a begin_episode
        torch.testing.assert_close(_cached(enc, stack), _plain(enc, stack))
    # a stack that moved on by three frames (the option was not asked for two steps) reuses the overlap
    seen.clear()
    torch.testing.assert_close(_cached(enc, ep1[5]), _plain(enc, ep1[5]))
    seen.clear()
    torch.testing.assert_close(_cached(enc, ep1[8]), _plain(enc, ep1[8]))
    assert sum(seen) == 3 + K  # three new frames (plus the plain reference's K)


def test_acting_cache_counts_frames_per_step(monkeypatch):
    enc = ObservationEncoder(frames_space(), SMALL).requires_grad_(False)
    seen = count_frames(monkeypatch, enc.main)
    stacks = episode_stacks(random_frames(10, 12))
    for stack in stacks:
        _cached(enc, stack)
    assert seen == [1] * len(stacks)  # the reset stack repeats frame 0: one frame; then one new frame per step


def test_trainable_encoders_take_the_plain_path(monkeypatch):
    """The cache computes every frame alone so that its output never depends on what was asked before; that only
    pays where weights stay fixed, so encoders with trainable parameters (changed at every update) do not use it."""
    enc = ObservationEncoder(frames_space(), SMALL)
    seen = count_frames(monkeypatch, enc.main)
    for stack in episode_stacks(random_frames(5, 13)):
        _cached(enc, stack)
    assert seen == [K] * 5


def test_cached_output_does_not_depend_on_the_cache_history():
    """Bit for bit, so a resumed run (empty caches) acts exactly as the uninterrupted one."""
    enc = ObservationEncoder(frames_space(), SMALL).requires_grad_(False)
    stacks = episode_stacks(random_frames(12, 14))
    warm = [_cached(enc, s) for s in stacks]
    for t in (3, 7, 11):
        cold = copy.deepcopy(enc)
        cold.main._act_cache = None
        assert torch.equal(_cached(cold, stacks[t]), warm[t])


def test_weights_key_sees_optimizer_steps_loads_and_in_place_writes():
    enc = ObservationEncoder(frames_space(), SMALL)
    opt = make_adam(enc.parameters(), 1e-3)  # fused Adam does not bump autograd version counters
    keys = [_weights_key(enc.main)[0]]
    enc({"image": torch.as_tensor(random_frames(K, 1)[None])}).sum().backward()
    opt.step()
    keys.append(_weights_key(enc.main)[0])
    enc.load_state_dict(copy.deepcopy(enc.state_dict()))
    keys.append(_weights_key(enc.main)[0])
    with torch.no_grad():
        enc.main.out[0].bias.add_(0.0)
    keys.append(_weights_key(enc.main)[0])
    assert len(set(keys)) == len(keys)
    assert _weights_key(enc.main)[1] is False and _weights_key(enc.main.requires_grad_(False))[1] is True


def test_acting_cache_is_not_state():
    enc = ObservationEncoder(frames_space(), SMALL).requires_grad_(False)
    keys = set(enc.state_dict())
    _cached(enc, episode_stacks(random_frames(3, 15))[2])
    assert enc.main._act_cache is not None and set(enc.state_dict()) == keys


def test_copied_encoder_does_not_use_the_originals_cache():
    enc = ObservationEncoder(frames_space(), SMALL).requires_grad_(False)
    stacks = episode_stacks(random_frames(6, 16))
    _cached(enc, stacks[2])
    other = copy.deepcopy(enc)  # new parameter storage: the copied cache's key no longer matches
    other.load_state_dict(ObservationEncoder(frames_space(), SMALL).state_dict())
    torch.testing.assert_close(_cached(other, stacks[3]), _plain(other, stacks[3]))


# ------------------------------------------------------------------ agents
def image_config(**kw):
    return tiny_config(env="ssoc/Corridor-v0", frame_stack=3, **SMALL_RUN, **kw)


def frozen_ssoc(beta_encoder: str, n: int = 3) -> SSOCAgent:
    cfg = image_config(algo="ssoc", max_options=n, beta_encoder=beta_encoder, beta_threshold=0.5)
    env = make_env(cfg.env, cfg.frame_stack)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    for _ in range(n - 1):
        agent.current.freeze()
        agent._begin_option()
    agent.current.freeze()
    with torch.no_grad():  # beta~_1 always says terminate: options 2 and 3 are asked at every step
        agent.options[0].beta.head.net[-1].bias.fill_(10.0)
    return agent


@pytest.mark.parametrize("beta_encoder", ["own", "critic"])
def test_ssoc_evaluation_with_cached_encoders_acts_as_the_plain_path(beta_encoder):
    agent = frozen_ssoc(beta_encoder)
    env = make_env("ssoc/Corridor-v0", 3)
    picked = set()
    for ep in range(2):
        obs, _ = env.reset(seed=ep)
        agent.begin_episode(training=False)
        done, t = False, 0
        while not done and t < 60:
            a = agent.act(obs, explore=False)
            picked.add(agent.act_info()["option"])
            with plain_paths():
                a0, i0, _ = agent.execute(obs, deterministic=True, need_flag=False)
            np.testing.assert_allclose(a, a0, rtol=1e-5, atol=1e-6)
            assert agent.act_info()["option"] == i0
            obs, _, terminated, truncated, _ = env.step(a)
            done, t = terminated or truncated, t + 1
    assert picked and 0 not in picked  # option 1 handed every state on: its actor, its beta and option 2's asked


def test_beta_on_the_critic_encoder():
    cfg = image_config(algo="ssoc", beta_encoder="critic")
    env = make_env(cfg.env, cfg.frame_stack)
    agent = SSOCAgent(env.observation_space, env.action_space, cfg)
    opt = agent.current
    assert all(not k.startswith("encoder") for k in opt.beta.state_dict())  # a head only
    assert opt.beta._shared[0] is opt.learner.encoder and opt.beta_target._shared[0] is opt.learner.target_encoder
    head_ids = {id(p) for p in opt.beta.head.parameters()}
    assert {id(p) for p in opt.beta.parameters()} == head_ids
    obs = agent._obs(make_env("ssoc/Corridor-v0", 3).reset(seed=0)[0])
    a = torch.zeros(1, 1)
    logits = opt.beta(obs, a)
    torch.testing.assert_close(logits, opt.beta.head(opt.learner.encoder(obs).detach(), a))
    logits.sum().backward()  # beta's loss reaches its head only
    assert all(p.grad is None for p in opt.learner.encoder.parameters())


@pytest.mark.parametrize("beta_encoder", ["own", "critic"])
def test_ssoc_image_resume_mid_option_2_is_exact(tmp_path, beta_encoder):
    """With option 1 frozen (its encoders act through the cache) the resumed run ends bit for bit where the
    uninterrupted one does."""
    cfg = image_config(
        algo="ssoc", max_options=2, steps=260, option_max_steps=120, learning_starts=20, batch_size=4,
        bce_rollout_transitions=40, checkpoint_every=20, beta_encoder=beta_encoder,
    )  # fmt: skip
    full, resumed = full_and_resumed(cfg, tmp_path, stop_after=200)
    assert resumed.agent.k == 2 and resumed.agent.options[0].frozen
    for a, b in zip(full.agent.options, resumed.agent.options, strict=True):
        for (k, x), y in zip(a.learner.state_dict().items(), b.learner.state_dict().values(), strict=True):
            assert torch.equal(x, y), k
        for (k, x), y in zip(a.beta.state_dict().items(), b.beta.state_dict().values(), strict=True):
            assert torch.equal(x, y), k


def test_image_sac_resume_is_exact(tmp_path):
    cfg = image_config(algo="sac", steps=120, learning_starts=20, batch_size=4, checkpoint_every=20)
    full, resumed = full_and_resumed(cfg, tmp_path, stop_after=90)
    full_sd, resumed_sd = full.agent.learner.state_dict(), resumed.agent.learner.state_dict()
    for k, x in full_sd.items():
        assert torch.equal(x, resumed_sd[k]), k


@pytest.mark.parametrize("algo", ["sac", "ssoc"])
def test_acting_and_evaluation_build_no_autograd_graph(tmp_path, algo):
    cfg = image_config(algo=algo, steps=40, learning_starts=10, batch_size=4, max_options=2)
    trainer = Trainer(cfg, tmp_path / "run", progress=False)
    agent = trainer.agent
    grad_modes: list[bool] = []
    nets = [m for o in agent.options for m in (o.learner, o.beta)] if algo == "ssoc" else [agent.learner]
    encoders = [m for net in nets for m in net.modules() if isinstance(m, ImageSequenceEncoder)]
    hooks = [e.register_forward_hook(lambda m, i, o: grad_modes.append(o.requires_grad)) for e in encoders]

    def watched(fn):  # noqa: ANN001, ANN202
        def call(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            grad_modes.clear()
            out = fn(*args, **kwargs)
            assert not any(grad_modes), f"{fn.__name__} built an autograd graph"
            return out

        return call

    agent.act = watched(agent.act)
    if algo == "ssoc":
        agent._decide_training = watched(agent._decide_training)  # the decision at s' inside observe
    trainer.train()
    evaluate(trainer.agent, cfg, 1)
    trainer.close()
    for h in hooks:
        h.remove()
