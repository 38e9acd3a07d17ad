"""The DCAE: the paper's layer structure, an exact fast transposed convolution, overfitting, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from learners.dcae import DCAE, DCAEConfig
from learners.layers import SubPixelConvTranspose2d, subpixel_conv_transpose2d
from learners.synthetic import disk_frames
from learners.train import DCAETrainConfig, evaluate_dcae, fit_dcae, seed_everything


def _layers(module: nn.Module, kind) -> list:
    return [m for m in module.modules() if isinstance(m, kind)]


def test_layer_structure_is_the_papers():
    model = DCAE(DCAEConfig.literal_paper())  # the paper read literally: LeakyReLU on every layer
    cfg = model.config
    assert (cfg.image_size, cfg.channels, cfg.feature_dim, cfg.dropout) == (130, 3, 10, 0.4)
    convs = _layers(model.encoder_conv, nn.Conv2d)
    assert [c.out_channels for c in convs] == [32, 16] and convs[0].in_channels == 3
    assert [fc.out_features for fc in _layers(model.encoder_fc, nn.Linear)] == [100, 10]
    # The decoder mirrors the encoder exactly.
    assert [fc.out_features for fc in _layers(model.decoder_fc, nn.Linear)] == [100, 16 * 32 * 32]
    deconvs = _layers(model.decoder_conv, nn.ConvTranspose2d)
    assert [d.out_channels for d in deconvs] == [32, 3] and deconvs[0].in_channels == 16
    # LeakyReLU after every weight layer, the output included; dropout 0.4 after the 100-unit layers.
    rows = model.layer_table()
    for k, (_, kind, _) in enumerate(rows):
        if kind in ("Conv2d", "Linear", "SubPixelConvTranspose2d"):
            assert rows[k + 1][1] == "LeakyReLU", rows[k:k + 2]
    assert not _layers(model, (nn.ReLU, nn.Sigmoid, nn.Tanh, nn.BatchNorm2d))
    drops = _layers(model, nn.Dropout)
    assert len(drops) == 2 and all(d.p == 0.4 for d in drops)
    shapes = dict((name, shape) for name, _, shape in rows)
    assert shapes["encoder_conv.0"] == (32, 65, 65) and shapes["encoder_conv.2"] == (16, 32, 32)
    assert shapes["encoder_fc.3"] == (10,) and rows[-1][2] == (3, 130, 130)


def test_default_features_are_linear_and_the_output_a_sigmoid():
    # Our reading of the interface layers (docs/learners.md): the paper's structure otherwise.
    model = DCAE()
    rows = model.layer_table()
    code = next(k for k, (name, kind, shape) in enumerate(rows) if name.startswith("encoder_fc") and shape == (10,))
    assert rows[code][1] == "Linear" and rows[code + 1][0].startswith("decoder_fc")
    assert rows[-1][1] == "Sigmoid"
    hidden = [k for k, (_, kind, _) in enumerate(rows[:-2]) if kind in ("Conv2d", "Linear", "SubPixelConvTranspose2d")
              and k != code]
    assert all(rows[k + 1][1] == "LeakyReLU" for k in hidden)
    with torch.no_grad():
        recon, _ = model.eval()(torch.rand(2, 3, 130, 130))
    assert float(recon.min()) >= 0.0 and float(recon.max()) <= 1.0


def test_depth_dcae_has_one_channel():
    model = DCAE(DCAEConfig(modality="depth")).eval()
    recon, z = model(torch.rand(2, 1, 130, 130))
    assert recon.shape == (2, 1, 130, 130) and z.shape == (2, 10)


@pytest.mark.parametrize(("c_in", "c_out", "k", "s", "p", "op", "side"), [
    (16, 32, 4, 2, 1, 1, 32), (32, 3, 4, 2, 1, 0, 65), (4, 5, 3, 2, 1, 1, 7), (4, 5, 2, 2, 0, 1, 7),
    (3, 2, 5, 3, 2, 2, 6), (3, 3, 3, 1, 1, 0, 8),
])
@pytest.mark.parametrize("channels_last", [False, True])
def test_subpixel_transposed_convolution_is_exact(c_in, c_out, k, s, p, op, side, channels_last):
    torch.manual_seed(0)
    ref = nn.ConvTranspose2d(c_in, c_out, k, s, p, output_padding=op)
    fast = SubPixelConvTranspose2d(c_in, c_out, k, s, p, output_padding=op)
    fast.load_state_dict(ref.state_dict())
    x = torch.randn(2, c_in, side, side)
    if channels_last:
        fast = fast.to(memory_format=torch.channels_last)
        x = x.contiguous(memory_format=torch.channels_last)
    x.requires_grad_(True)
    y_ref, y_fast = ref(x), fast(x)
    assert y_ref.shape == y_fast.shape
    torch.testing.assert_close(y_fast, y_ref, atol=1e-5, rtol=1e-5)
    g = torch.randn_like(y_ref)
    grads_ref = torch.autograd.grad(y_ref, (x, ref.weight, ref.bias), g)
    grads_fast = torch.autograd.grad(y_fast, (x, fast.weight, fast.bias), g)
    for a, b in zip(grads_fast, grads_ref, strict=True):
        torch.testing.assert_close(a, b, atol=1e-3, rtol=1e-4)
    assert torch.equal(subpixel_conv_transpose2d(x, ref.weight, ref.bias, s, p, op), y_fast)


def test_fast_and_plain_decoders_share_weights():
    fast, plain = DCAE(DCAEConfig(fast_deconv=True)).eval(), DCAE(DCAEConfig(fast_deconv=False)).eval()
    plain.load_state_dict(fast.state_dict())
    x = torch.rand(2, 3, 130, 130)
    torch.testing.assert_close(fast(x)[0], plain(x)[0], atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize(("kwargs", "hint"), [
    ({"modality": "ir"}, "use 'rgb'"),
    ({"kernel_sizes": (4,)}, "give one per convolution"),
    ({"dropout": 1.0}, "paper uses 0.4"),
    ({"norm": "layer"}, "norm="),
    ({"image_size": 4, "strides": (4, 4)}, "smaller strides"),
])
def test_config_errors_say_what_to_change(kwargs, hint):
    with pytest.raises(ValueError, match=hint):
        DCAEConfig(**kwargs)


def test_config_round_trips_through_a_dict():
    cfg = DCAEConfig(modality="depth", conv_channels=(8, 4), norm="batch")
    assert DCAEConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown fields"):
        DCAEConfig.from_dict({**cfg.to_dict(), "colour": 1})


def _small_batch() -> np.ndarray:
    frames = [disk_frames(1, pos, bowl, phase=k)[0] for k, (pos, bowl) in
              enumerate([("s1", "yellow"), ("s4", "green"), ("s7", "yellow"), ("s1", "green")])]
    return np.ascontiguousarray(np.concatenate(frames).transpose(0, 3, 1, 2))


def test_overfits_a_small_batch():
    images = _small_batch()
    x = images / 255.0
    mean_image_mse = float(((x - x.mean(0)) ** 2).mean())  # the best a constant output can do
    seed_everything(0)
    model = DCAE(DCAEConfig(dropout=0.0))
    before = evaluate_dcae(model, images)["novelty"].mean()
    fit_dcae(model, images, None, DCAETrainConfig(epochs=200, batch_size=4, progress=False))
    after = evaluate_dcae(model, images)["novelty"].mean()
    assert after < before / 50, (before, after)
    assert after < mean_image_mse, (after, mean_image_mse)


def test_training_is_reproducible_by_seed():
    images = np.concatenate([_small_batch(), _small_batch()[::-1]])

    def run(seed: int) -> tuple[dict, list]:
        seed_everything(seed)
        model = DCAE()
        history = fit_dcae(model, images, images[:2], DCAETrainConfig(epochs=2, batch_size=4, seed=seed,
                                                                      progress=False))
        return model.state_dict(), history["train_loss"] + history["held_out_loss"]

    (a, la), (b, lb), (c, _) = run(7), run(7), run(8)
    assert la == lb
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_mc_features_vary_only_with_dropout():
    model = DCAE().eval()
    x = torch.rand(3, 3, 130, 130)
    draws = model.mc_features(x, 5)
    assert draws.shape == (5, 3, 10) and draws.var(0).sum() > 0
    assert not model.training and all(not m.training for m in model.modules())
    deterministic = DCAE(DCAEConfig(dropout=0.0)).eval().mc_features(x, 3)
    assert torch.allclose(deterministic[0], deterministic[1])


def test_a_config_saved_before_code_activation_existed_loads_with_its_leaky_relu_features():
    saved = DCAEConfig.literal_paper().to_dict()
    del saved["code_activation"]  # what checkpoints written before the field existed hold
    assert DCAEConfig.from_dict(saved).code_activation == "leaky_relu"
    assert DCAEConfig.from_dict(DCAEConfig().to_dict()) == DCAEConfig()


@pytest.mark.parametrize(("c_in", "c_out", "side", "op"), [(16, 32, 32, 1), (32, 3, 65, 0)])
def test_subpixel_gradients_under_bf16_autocast_match_autograds(c_in, c_out, side, op):
    """The written-out backward keeps autocast's dtype: its gradients are the plain layer's, to bf16 rounding."""
    torch.manual_seed(0)
    ref = nn.ConvTranspose2d(c_in, c_out, 4, 2, 1, output_padding=op)
    fast = SubPixelConvTranspose2d(c_in, c_out, 4, 2, 1, output_padding=op).to(memory_format=torch.channels_last)
    fast.load_state_dict(ref.state_dict())
    x = torch.randn(4, c_in, side, side, requires_grad=True)
    grads = []
    for layer in (ref, fast):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y = layer(x)
        assert y.dtype == torch.bfloat16
        grads.append(torch.autograd.grad(y.float().square().sum(), (x, layer.weight, layer.bias)))
    for a, b in zip(*grads, strict=True):
        assert a.dtype == b.dtype == torch.float32
        assert (a - b).norm() <= 0.02 * b.norm()
