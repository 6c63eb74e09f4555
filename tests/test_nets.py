import gymnasium as gym
import numpy as np
import pytest
import torch

from ssoc.nets import (
    EncoderConfig,
    GaussianPolicy,
    NatureCNN,
    ObservationEncoder,
    QHead,
    TerminationHead,
    obs_to_tensors,
    tanh_gaussian_log_prob,
)


def frames_space(k, h, w, c):
    return gym.spaces.Box(0, 255, (k, h, w, c), np.uint8)


def test_corridor_encoder_shapes():
    space = frames_space(10, 36, 64, 1)
    enc = ObservationEncoder(space, EncoderConfig())
    x = torch.randint(0, 256, (3, 10, 36, 64, 1), dtype=torch.uint8)
    out = enc({"image": x})
    assert out.shape == (3, 256)


def test_encoder_shares_the_frame_cnn_across_frames():
    """Swapping two frames changes the output only through the 1D temporal layers: the per-frame
    features are the same CNN applied to each frame."""
    enc = ObservationEncoder(frames_space(4, 36, 64, 3), EncoderConfig()).main
    x = torch.randint(0, 256, (2, 4, 36, 64, 3), dtype=torch.uint8)
    per_frame = enc.frame_proj(enc.cnn(x[:, 1].permute(0, 3, 1, 2).float() / 255))
    batched = enc.frame_proj(enc.cnn(x.reshape(8, 36, 64, 3).permute(0, 3, 1, 2).float() / 255))
    torch.testing.assert_close(batched.reshape(2, 4, -1)[:, 1], per_frame)


def test_duckietown_encoder_variant():
    cfg = EncoderConfig(conv_kernels=(5, 3, 2), temporal_layers=7)
    enc = ObservationEncoder(frames_space(4, 90, 160, 1), cfg)
    assert enc({"image": torch.zeros(2, 4, 90, 160, 1, dtype=torch.uint8)}).shape == (2, 256)
    convs1d = [m for m in enc.main.temporal if isinstance(m, torch.nn.Conv1d)]
    assert len(convs1d) == 7
    assert enc.main.cnn[4].kernel_size == (2, 2)


def test_nature_cnn_and_dict_extras():
    enc = ObservationEncoder(frames_space(4, 84, 84, 1), EncoderConfig(kind="nature"))
    assert isinstance(enc.main, NatureCNN)
    assert enc({"image": torch.zeros(5, 4, 84, 84, 1, dtype=torch.uint8)}).shape == (5, 512)
    space = gym.spaces.Dict(
        {"image": frames_space(4, 36, 64, 1), "instruction": gym.spaces.Box(0, 1, (3,), np.float32)}
    )
    enc = ObservationEncoder(space, EncoderConfig(extra_embed=32))
    assert enc.out_dim == 256 + 32
    obs = {"image": np.zeros((4, 36, 64, 1), np.uint8), "instruction": np.array([0, 1, 0], np.float32)}
    assert enc(obs_to_tensors(obs, space, "cpu")).shape == (1, 288)


def test_mlp_encoder_for_vector_obs():
    space = gym.spaces.Box(-1, 1, (3,), np.float32)
    enc = ObservationEncoder(space, EncoderConfig(mlp_hidden=(32, 32)))
    assert enc(obs_to_tensors(np.zeros(3, np.float32), space, "cpu")).shape == (1, 32)


def test_unknown_encoder_kind():
    with pytest.raises(ValueError, match="unknown encoder kind"):
        ObservationEncoder(frames_space(4, 36, 64, 1), EncoderConfig(kind="resnet"))


def test_tanh_log_prob_matches_change_of_variables():
    torch.manual_seed(0)
    mu, log_std = torch.randn(1000, 1), torch.randn(1000, 1).clamp(-1.5, 1.0)
    x = mu + log_std.exp() * torch.randn_like(mu) * 3  # include large |x| (saturated tanh)
    ours = tanh_gaussian_log_prob(x, mu, log_std)
    a = torch.tanh(x.double())
    ref = torch.distributions.Normal(mu.double(), log_std.exp().double()).log_prob(x.double()) - torch.log(
        1 - a.pow(2) + 1e-300
    )
    mask = a.abs().squeeze() < 1 - 1e-9  # where the naive reference is still accurate
    torch.testing.assert_close(ours[mask].double(), ref.squeeze()[mask], rtol=1e-5, atol=1e-4)
    assert torch.isfinite(ours).all()


def test_tanh_density_integrates_to_one():
    mu, log_std = torch.tensor([[0.3]]), torch.tensor([[-0.2]])
    a = torch.linspace(-1 + 1e-6, 1 - 1e-6, 200001)
    x = torch.atanh(a).unsqueeze(1)
    dens = tanh_gaussian_log_prob(x, mu.expand(len(a), 1), log_std.expand(len(a), 1)).exp()
    assert abs(torch.trapezoid(dens, a).item() - 1.0) < 1e-3


def test_policy_sample_in_bounds_and_heads_shapes():
    pol = GaussianPolicy(8, 2)
    a, logp = pol.sample(torch.randn(6, 8))
    assert a.shape == (6, 2) and logp.shape == (6,) and (a.abs() <= 1).all()
    a_det, _ = pol.sample(torch.randn(6, 8), deterministic=True)
    assert a_det.shape == (6, 2)
    q = QHead(8, 2)
    assert q(torch.randn(6, 8), a).shape == (6,)
    beta = TerminationHead(8, 2)
    p = beta.prob(torch.randn(6, 8), a)
    assert ((p > 0) & (p < 1)).all()
