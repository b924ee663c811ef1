"""``--message-init identity``: every message-passing level starts as the identity (a gated
residual from 0), so a model that takes a baseline's encoder and decoder starts with the
baseline's outputs (issue 35: no clean-data tax from the start)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from train.models.net import CollaborativeNet  # noqa: E402


@pytest.mark.parametrize("model", ["mp", "mp-pose", "mp-att", "baseline-mp"])
def test_identity_start_gives_the_baselines_outputs(model: str) -> None:
    torch.manual_seed(0)
    kw = dict(tasks=("depth", "seg"), num_cameras=3, num_classes=4, image_size=(32, 32),
              width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8))
    base = CollaborativeNet("baseline", **kw).eval()
    net = CollaborativeNet(model, message_init="identity", **kw).eval()
    paper = CollaborativeNet(model, **kw).eval()
    for other in (net, paper):
        missing = other.load_state_dict(base.state_dict(), strict=False).missing_keys
        assert all(k.startswith(("levels.", "gates")) for k in missing)
    assert net.gates is not None and float(net.gates.abs().sum()) == 0.0 and paper.gates is None
    image = torch.rand(2, 3, 3, 32, 32)
    p_ij = torch.rand(2, 3, 3, 9)
    adjacency = ~torch.eye(3, dtype=torch.bool).expand(2, 3, 3)
    with torch.no_grad():
        want, got = (m(image, p_ij, adjacency) for m in (base, net))
    for key in ("depth", "seg"):
        assert torch.allclose(got[key], want[key], atol=1e-6)
