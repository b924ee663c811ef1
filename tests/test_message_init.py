"""``--message-init identity``: every message-passing level starts as the identity (a residual
through a 1x1 convolution from zero), so a model that takes a baseline's encoder and decoder
starts with the baseline's outputs, and the message still gets a gradient from the first step."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from train.models.net import CollaborativeNet  # noqa: E402

KW = dict(tasks=("depth", "seg"), num_cameras=3, num_classes=4, image_size=(32, 32),
          width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8))
MODELS = ["mp", "mp-pose", "mp-att", "baseline-mp"]


def _inputs():
    g = torch.Generator().manual_seed(1)
    image = torch.rand(2, 3, 3, 32, 32, generator=g)
    p_ij = torch.rand(2, 3, 3, 9, generator=g)
    adjacency = ~torch.eye(3, dtype=torch.bool).expand(2, 3, 3)
    return image, p_ij, adjacency


def _from_baseline(model: str):
    torch.manual_seed(0)
    base = CollaborativeNet("baseline", **KW).eval()
    net = CollaborativeNet(model, message_init="identity", **KW).eval()
    missing = net.load_state_dict(base.state_dict(), strict=False).missing_keys
    assert missing and all(k.startswith(("levels.", "mixers.")) for k in missing)
    return base, net


@pytest.mark.parametrize("model", MODELS)
def test_identity_start_gives_the_baselines_outputs(model: str) -> None:
    base, net = _from_baseline(model)
    paper = CollaborativeNet(model, **KW).eval()
    assert paper.mixers is None and net.mixers is not None
    assert all(float(m.weight.detach().abs().sum()) == 0.0 for m in net.mixers)
    with torch.no_grad():
        want, got = (m(*_inputs()) for m in (base, net))
    for key in ("depth", "seg"):
        assert torch.allclose(got[key], want[key], atol=1e-6)


@pytest.mark.parametrize("model", MODELS)
def test_the_message_learns_from_the_first_step(model: str) -> None:
    """Every weight of the zero-started mixer gets a gradient in the first backward pass, one
    Adam step moves the outputs off the baseline's, and the level's own weights (where it has
    any) then get a gradient too."""
    base, net = _from_baseline(model)
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)

    def loss() -> torch.Tensor:
        out = net(*_inputs())
        return out["depth"].mean() + out["seg"].square().mean()

    loss().backward()
    for mixer in net.mixers:
        assert bool((mixer.weight.grad != 0).all())
    opt.step()
    opt.zero_grad()
    loss().backward()
    for level in net.levels:
        own = [p.grad for p in level.parameters()]
        assert not own or sum(float(g.abs().sum()) for g in own if g is not None) > 0
    net.eval()
    with torch.no_grad():
        moved = net(*_inputs())["seg"]
        want = base(*_inputs())["seg"]
    assert not torch.allclose(moved, want, atol=1e-6)
