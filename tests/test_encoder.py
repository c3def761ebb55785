"""torchrl_attention.encoder: the default encoder phi (make_encoder), its FastTanh activation and the
fused TanhMLP node, against the plain layers and float64 references."""
import pytest
import torch
from torch import nn

from torchrl_attention import make_encoder


def test_fast_tanh_is_tanh_with_tanh_gradient():
    from torchrl_attention.encoder import FastTanh

    x = torch.linspace(-12.0, 12.0, 100_001, requires_grad=True)
    y = FastTanh()(x)
    want = torch.tanh(x.detach().double())
    assert (y.detach().double() - want).abs().max() < 3e-7
    assert torch.isfinite(FastTanh()(torch.tensor([-1e4, 1e4]))).all()
    (grad,) = torch.autograd.grad(y, x, torch.ones_like(y))
    torch.testing.assert_close(grad.double(), 1.0 - want.square(), rtol=0, atol=1e-6)
    enc = make_encoder(3, num_cells=(5,))
    assert isinstance(enc[1], FastTanh)
    x3 = torch.randn(4, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda z: FastTanh()(z), (x3,))


def test_make_encoder_orthogonal_init_has_gain_sqrt2_on_every_layer():
    encoder = make_encoder(5, embed_dim=4, num_cells=(8, 8), init="orthogonal")
    for layer in (m for m in encoder if isinstance(m, nn.Linear)):
        w = layer.weight.detach().double()
        small = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w  # orthogonal rows or columns, scaled
        torch.testing.assert_close(small, 2.0 * torch.eye(small.shape[0], dtype=torch.float64), atol=1e-5, rtol=0)
        assert torch.all(layer.bias == 0)
    default = make_encoder(5, embed_dim=4, num_cells=(8, 8))
    assert not torch.all(default[0].bias == 0)


@pytest.mark.parametrize("num_cells", [(64, 64), (5,), ()])
@pytest.mark.parametrize("obs_dim", [3, 70])  # narrow first layer (transposed weight gradient) and wide
def test_tanh_mlp_fused_node_matches_the_layers(num_cells, obs_dim):
    from torchrl_attention.encoder import TanhMLP

    torch.manual_seed(0)
    enc = make_encoder(obs_dim, embed_dim=6, num_cells=num_cells).double()
    assert isinstance(enc, TanhMLP)
    x = torch.randn(2, 50, obs_dim, dtype=torch.float64, requires_grad=True)
    outputs = []
    for forward in (enc, lambda z: nn.Sequential.forward(enc, z)):
        enc.zero_grad(set_to_none=True)
        x.grad = None
        y = forward(x)
        y.backward(torch.linspace(-1, 1, y.numel(), dtype=torch.float64).reshape(y.shape))
        outputs.append([y.detach(), x.grad] + [p.grad for p in enc.parameters()])
    for fused, layered in zip(*outputs):
        torch.testing.assert_close(fused, layered, rtol=1e-12, atol=1e-12)
    assert torch.autograd.gradcheck(lambda z, *p: enc(z), (x[0, :4].detach().requires_grad_(),))
    params = [p.detach().clone().requires_grad_() for p in enc.parameters()]
    from torchrl_attention.encoder import _TanhMLPFunction

    assert torch.autograd.gradcheck(_TanhMLPFunction.apply, (x[0, :4].detach(), *params))


def test_tanh_mlp_forward_is_bitwise_the_layers_in_float32():
    torch.manual_seed(1)
    enc = make_encoder(9, embed_dim=16)
    x = torch.randn(300, 9)
    assert torch.equal(enc(x), nn.Sequential.forward(enc, x))


def test_tanh_mlp_falls_back_to_the_layers_when_not_fusable():
    from torchrl_attention.encoder import FastTanh, TanhMLP

    no_bias = TanhMLP(nn.Linear(3, 4, bias=False), FastTanh(), nn.Linear(4, 2))
    other = TanhMLP(nn.Linear(3, 4), nn.ReLU(), nn.Linear(4, 2))
    x = torch.randn(5, 3)
    for mlp in (no_bias, other):
        torch.testing.assert_close(mlp(x), nn.Sequential.forward(mlp, x), rtol=0, atol=0)
    enc = make_encoder(3, embed_dim=2)
    head = enc[:2]  # slicing keeps the class; a Linear -> FastTanh prefix runs layer by layer
    torch.testing.assert_close(head(x), nn.Sequential.forward(head, x), rtol=0, atol=0)
    # under torch.func transforms the layers run, so per-sample gradients work
    params = dict(enc.named_parameters())
    per_sample = torch.func.vmap(torch.func.grad(
        lambda p, z: torch.func.functional_call(enc, p, (z,)).sum()), in_dims=(None, 0))(params, x)
    assert per_sample["0.weight"].shape == (5, *enc[0].weight.shape)


def test_make_encoder_bad_init_raises():
    with pytest.raises(ValueError, match="init must be 'default' or 'orthogonal'"):
        make_encoder(3, init="xavier")
