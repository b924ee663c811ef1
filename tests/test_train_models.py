"""Models: encoder parity with torchvision, shapes, equivariance, attention, FiLM, messages."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from train.config import DECODERS, MODELS, TASKS, TrainConfig
from train.data import relative_poses
from train.models import CollaborativeNet, bandwidth
from train.models.encoder import MobileNetV2Encoder, feature_size
from train.models.message import (
    AttentionMessage,
    PlainMessage,
    PoseMessage,
    film,
    mean_aggregate,
    softmax_incoming,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")

# torchvision.models.mobilenet_v2().features, transcribed from torchvision's module tree:
# "<key> conv <out> <in/groups> <kh> <kw>" is a Conv2d weight; "<key> bn <C>" a BatchNorm2d,
# whose state dict has weight, bias, running_mean, running_var (C,) and num_batches_tracked ().
TORCHVISION_FEATURES = """
0.0 conv 32 3 3 3
0.1 bn 32
1.conv.0.0 conv 32 1 3 3
1.conv.0.1 bn 32
1.conv.1 conv 16 32 1 1
1.conv.2 bn 16
2.conv.0.0 conv 96 16 1 1
2.conv.0.1 bn 96
2.conv.1.0 conv 96 1 3 3
2.conv.1.1 bn 96
2.conv.2 conv 24 96 1 1
2.conv.3 bn 24
3.conv.0.0 conv 144 24 1 1
3.conv.0.1 bn 144
3.conv.1.0 conv 144 1 3 3
3.conv.1.1 bn 144
3.conv.2 conv 24 144 1 1
3.conv.3 bn 24
4.conv.0.0 conv 144 24 1 1
4.conv.0.1 bn 144
4.conv.1.0 conv 144 1 3 3
4.conv.1.1 bn 144
4.conv.2 conv 32 144 1 1
4.conv.3 bn 32
5.conv.0.0 conv 192 32 1 1
5.conv.0.1 bn 192
5.conv.1.0 conv 192 1 3 3
5.conv.1.1 bn 192
5.conv.2 conv 32 192 1 1
5.conv.3 bn 32
6.conv.0.0 conv 192 32 1 1
6.conv.0.1 bn 192
6.conv.1.0 conv 192 1 3 3
6.conv.1.1 bn 192
6.conv.2 conv 32 192 1 1
6.conv.3 bn 32
7.conv.0.0 conv 192 32 1 1
7.conv.0.1 bn 192
7.conv.1.0 conv 192 1 3 3
7.conv.1.1 bn 192
7.conv.2 conv 64 192 1 1
7.conv.3 bn 64
8.conv.0.0 conv 384 64 1 1
8.conv.0.1 bn 384
8.conv.1.0 conv 384 1 3 3
8.conv.1.1 bn 384
8.conv.2 conv 64 384 1 1
8.conv.3 bn 64
9.conv.0.0 conv 384 64 1 1
9.conv.0.1 bn 384
9.conv.1.0 conv 384 1 3 3
9.conv.1.1 bn 384
9.conv.2 conv 64 384 1 1
9.conv.3 bn 64
10.conv.0.0 conv 384 64 1 1
10.conv.0.1 bn 384
10.conv.1.0 conv 384 1 3 3
10.conv.1.1 bn 384
10.conv.2 conv 64 384 1 1
10.conv.3 bn 64
11.conv.0.0 conv 384 64 1 1
11.conv.0.1 bn 384
11.conv.1.0 conv 384 1 3 3
11.conv.1.1 bn 384
11.conv.2 conv 96 384 1 1
11.conv.3 bn 96
12.conv.0.0 conv 576 96 1 1
12.conv.0.1 bn 576
12.conv.1.0 conv 576 1 3 3
12.conv.1.1 bn 576
12.conv.2 conv 96 576 1 1
12.conv.3 bn 96
13.conv.0.0 conv 576 96 1 1
13.conv.0.1 bn 576
13.conv.1.0 conv 576 1 3 3
13.conv.1.1 bn 576
13.conv.2 conv 96 576 1 1
13.conv.3 bn 96
14.conv.0.0 conv 576 96 1 1
14.conv.0.1 bn 576
14.conv.1.0 conv 576 1 3 3
14.conv.1.1 bn 576
14.conv.2 conv 160 576 1 1
14.conv.3 bn 160
15.conv.0.0 conv 960 160 1 1
15.conv.0.1 bn 960
15.conv.1.0 conv 960 1 3 3
15.conv.1.1 bn 960
15.conv.2 conv 160 960 1 1
15.conv.3 bn 160
16.conv.0.0 conv 960 160 1 1
16.conv.0.1 bn 960
16.conv.1.0 conv 960 1 3 3
16.conv.1.1 bn 960
16.conv.2 conv 160 960 1 1
16.conv.3 bn 160
17.conv.0.0 conv 960 160 1 1
17.conv.0.1 bn 960
17.conv.1.0 conv 960 1 3 3
17.conv.1.1 bn 960
17.conv.2 conv 320 960 1 1
17.conv.3 bn 320
18.0 conv 1280 320 1 1
18.1 bn 1280
"""
#: Parameters of torchvision's mobilenet_v2: 3,504,872 in all, minus the classifier's
#: Linear(1280, 1000) = 1,281,000.
TORCHVISION_FEATURE_PARAMETERS = 3_504_872 - 1_281_000

TINY = dict(width_mult=0.25, feature_channels=16, decoder_channels=(8, 8, 8, 8, 8))


def torchvision_state_shapes() -> dict[str, tuple[int, ...]]:
    shapes: dict[str, tuple[int, ...]] = {}
    for line in TORCHVISION_FEATURES.strip().splitlines():
        key, kind, *dims = line.split()
        key = f"features.{key}"
        if kind == "conv":
            shapes[f"{key}.weight"] = tuple(int(d) for d in dims)
        else:
            c = (int(dims[0]),)
            for name in ("weight", "bias", "running_mean", "running_var"):
                shapes[f"{key}.{name}"] = c
            shapes[f"{key}.num_batches_tracked"] = ()
    return shapes


def test_encoder_keys_and_shapes_match_torchvision():
    enc = MobileNetV2Encoder()
    ours = {k: tuple(v.shape) for k, v in enc.state_dict().items()}
    expected = torchvision_state_shapes()
    assert list(ours) == list(expected)  # same keys, same order
    assert ours == expected
    assert sum(p.numel() for p in enc.parameters()) == TORCHVISION_FEATURE_PARAMETERS


def test_encoder_loads_a_torchvision_state_dict_strictly(tmp_path):
    state = {k: torch.randn(s) if s else torch.tensor(7)
             for k, s in torchvision_state_shapes().items()}
    state["classifier.1.weight"] = torch.zeros(1000, 1280)  # a full model's file loads too
    path = tmp_path / "mobilenet_v2.pth"
    torch.save(state, path)
    enc = MobileNetV2Encoder()
    enc.load_torchvision(str(path))
    assert torch.equal(enc.state_dict()["features.18.0.weight"], state["features.18.0.weight"])


def test_encoder_output_size_and_width_mult():
    enc = MobileNetV2Encoder(width_mult=0.25).eval()
    assert enc.out_channels == 1280  # torchvision keeps 1280 below width 1
    with torch.no_grad():
        y = enc(torch.zeros(1, 3, 70, 100))
    assert y.shape == (1, 1280, *feature_size(70, 100)) == (1, 1280, 3, 4)
    assert MobileNetV2Encoder(width_mult=0.25, feature_channels=24).out_channels == 24


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 4, 4) random rigid transforms."""
    poses = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        poses[i, :3, :3] = q * np.sign(np.linalg.det(q))
        poses[i, :3, 3] = rng.normal(scale=5.0, size=3)
    return poses


def inputs(b: int, n: int, size=(32, 32), seed: int = 0):
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)
    image = torch.randn(b, n, 3, *size, generator=gen)
    poses = np.stack([random_poses(rng, n) for _ in range(b)])
    p_ij = torch.from_numpy(np.stack([relative_poses(p) for p in poses])).float()
    adj = ~torch.eye(n, dtype=torch.bool).expand(b, n, n)
    return image, p_ij, adj, poses


def tiny(model: str, task: str = "both", n: int = 3, size=(32, 32), **kw) -> CollaborativeNet:
    torch.manual_seed(0)
    tasks = ("depth", "seg") if task == "both" else (task,)
    args = {**TINY, **kw}
    return CollaborativeNet(model, tasks, n, 11, size, **args).eval()


@pytest.mark.parametrize("decoder", DECODERS)
@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("model", MODELS)
def test_output_shapes_every_model_and_task(model, task, decoder):
    net = tiny(model, task, size=(40, 48), decoder=decoder)
    image, p_ij, adj, _ = inputs(2, 3, size=(40, 48))
    with torch.no_grad():
        out = net(image, p_ij, adj)
    assert set(out) == set(TrainConfig(data=("x",), task=task).tasks)
    if "depth" in out:
        assert out["depth"].shape == (2, 3, 40, 48)
        assert (out["depth"] > 0).all()
    if "seg" in out:
        assert out["seg"].shape == (2, 3, 11, 40, 48)


@pytest.mark.parametrize("decoder", DECODERS)
@pytest.mark.parametrize("model", ["mp", "mp-pose", "mp-att"])
def test_permutation_equivariance(model, decoder):
    net = tiny(model, levels=2, decoder=decoder)
    image, _, adj, poses = inputs(1, 4)
    perm = [2, 0, 3, 1]
    p_ij = torch.from_numpy(relative_poses(poses[0])).float()[None]
    p_perm = torch.from_numpy(relative_poses(poses[0][perm])).float()[None]
    with torch.no_grad():
        out = net(image, p_ij, adj)
        out_perm = net(image[:, perm], p_perm, adj)
    for key in out:
        torch.testing.assert_close(out_perm[key], out[key][:, perm], rtol=1e-4, atol=1e-5)


def test_baseline_mp_is_not_permutation_equivariant():
    net = tiny("baseline-mp")
    image, p_ij, adj, _ = inputs(1, 3)
    perm = [1, 2, 0]
    with torch.no_grad():
        out = net(image, p_ij, adj)["depth"]
        out_perm = net(image[:, perm], p_ij, adj)["depth"]
    assert not torch.allclose(out_perm, out[:, perm], atol=1e-5)


@pytest.mark.parametrize("decoder", DECODERS)
def test_baseline_robots_are_independent(decoder):
    net = tiny("baseline", decoder=decoder)
    image, p_ij, adj, _ = inputs(1, 3)
    other = image.clone()
    other[:, 1:] = torch.randn_like(other[:, 1:])
    with torch.no_grad():
        a = net(image, p_ij, adj)["depth"][:, 0]
        b = net(other, p_ij, adj)["depth"][:, 0]
    torch.testing.assert_close(a, b)


def impulse_footprint(net: CollaborativeNet, stride: int, cell: tuple[int, int],
                      size=(64, 64)) -> tuple[torch.Tensor, torch.Tensor]:
    """Where robot 0's outputs change when the feature its decoder receives at ``stride``
    (32: the node feature ``[h0 || hL]``; 16/8/4: the encoder's skips) changes at one cell.

    Returns:
        (H, W) bool of robot 0's changed pixels, and the largest change of the other robots.
    """
    image, p_ij, adj, _ = inputs(1, 3, size=size)
    r, c = cell

    def poke(module, args):
        x, out_size, skips = args
        if stride == 32:
            x = x.clone()
            x[0, :, r, c] += 5.0  # robot 0 of frame 0 (rows of x are B * N robot images)
            return x, out_size, skips
        e = skips[stride].clone()
        e[0, :, r, c] += 5.0
        return x, out_size, {**skips, stride: e}

    with torch.no_grad():
        base = net(image, p_ij, adj)
        hook = net.decoder.register_forward_pre_hook(poke)
        poked = net(image, p_ij, adj)
        hook.remove()
    change = (poked["seg"] - base["seg"]).abs().sum(2) + (poked["depth"] - base["depth"]).abs()
    return change[0, 0] > 0, change[0, 1:].abs().max()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize(("stride", "cell"), [(8, (3, 4)), (4, (7, 9))])
def test_skip_decoder_output_stride_is_at_most_8(model, stride, cell):
    # One cell of the stride-s feature changes the output only around that cell's s x s
    # pixels: the output resolves detail at stride s, not at the node feature's 32.
    net = tiny(model, size=(64, 64), decoder="skip")
    changed, others = impulse_footprint(net, stride, cell)
    rows, cols = torch.nonzero(changed, as_tuple=True)
    r, c = cell
    assert changed[r * stride:(r + 1) * stride, c * stride:(c + 1) * stride].any()
    assert rows.min() >= (r - 1) * stride and rows.max() < (r + 2) * stride
    assert cols.min() >= (c - 1) * stride and cols.max() < (c + 2) * stride
    assert others == 0  # a robot's skips are its own: nothing reaches the other robots


def test_a_node_feature_cell_reaches_far_wider_than_a_skip_cell():
    # The contrast: the paper's decoder (and the node-feature path of both) spreads one
    # stride-32 cell over more than 32 pixels each way.
    for decoder in DECODERS:
        changed, _ = impulse_footprint(tiny("mp-pose", size=(64, 64), decoder=decoder), 32,
                                       (0, 1))
        rows, cols = torch.nonzero(changed, as_tuple=True)
        assert int(cols.max() - cols.min()) + 1 > 32 and int(rows.max() - rows.min()) + 1 > 32


def test_skip_and_paper_decoders_share_the_paper_weights_names():
    # The skip decoder is the paper's plus laterals: a paper checkpoint's decoder keys are a
    # subset of a skip model's, and the paper model has no lateral weights at all.
    paper = set(tiny("mp-pose", decoder="paper").state_dict())
    skip = set(tiny("mp-pose", decoder="skip").state_dict())
    assert paper < skip
    assert {k.split(".")[1] for k in skip - paper} == {"lateral"}


def test_separate_segmentation_decoder():
    net = tiny("mp", seg_head="separate", decoder="skip")
    assert net.decoder.seg_head is None and net.seg_decoder.depth_head is None
    image, p_ij, adj, _ = inputs(1, 3)
    with torch.no_grad():
        out = net(image, p_ij, adj)
    assert out["seg"].shape == (1, 3, 11, 32, 32) and out["depth"].shape == (1, 3, 32, 32)


def test_mean_aggregate_by_hand():
    m = torch.arange(2 * 3 * 3, dtype=torch.float32).view(2, 3, 3, 1, 1, 1)  # (B, Ni, Nj, ...)
    adj = torch.tensor([[[0, 1, 1], [1, 0, 0], [1, 0, 0]],
                        [[0, 0, 0], [0, 0, 0], [0, 0, 0]]], dtype=torch.bool)
    out = mean_aggregate(m, adj)[..., 0, 0, 0]  # (B, Nj)
    # node 0 hears from 1 and 2: (m[1,0] + m[2,0]) / 2; node 1 from 0; node 2 from 0.
    expected0 = torch.tensor([(3 + 6) / 2, 1.0, 2.0])
    torch.testing.assert_close(out[0], expected0)
    torch.testing.assert_close(out[1], torch.zeros(3))  # no neighbours -> zeros


@pytest.mark.parametrize("layer", ["mp", "mp-pose", "mp-att"])
def test_robot_without_neighbours_receives_zeros(layer):
    c, size = 4, (2, 3)
    torch.manual_seed(0)
    module = {"mp": PlainMessage(), "mp-pose": PoseMessage(c, 8),
              "mp-att": AttentionMessage(c, size, heads=2)}[layer]
    h = torch.randn(1, 3, c, *size, requires_grad=True)
    p_ij = torch.randn(1, 3, 3, 9)
    adj = torch.tensor([[[0, 1, 0], [1, 0, 0], [0, 0, 0]]], dtype=torch.bool)  # robot 2 alone
    out = module(h, p_ij, adj)
    assert torch.isfinite(out).all()
    assert torch.equal(out[0, 2], torch.zeros(c, *size))
    assert out[0, 0].abs().sum() > 0
    out.sum().backward()  # and gradients stay finite
    assert torch.isfinite(h.grad).all()
    assert all(torch.isfinite(p.grad).all() for p in module.parameters())


def test_attention_sums_to_one_over_incoming_edges():
    torch.manual_seed(0)
    att = AttentionMessage(channels=4, size=(2, 2), heads=3)
    h = torch.randn(2, 4, 4, 2, 2)
    adj = torch.rand(2, 4, 4) > 0.3
    adj &= ~torch.eye(4, dtype=torch.bool)
    adj[0, :, 1] = False  # robot 1 of frame 0 hears nobody
    adj[1] = ~torch.eye(4, dtype=torch.bool)
    w = att.attention(h, adj)  # (B, D, Ni, Nj)
    assert w.shape == (2, 3, 4, 4)
    incoming = adj.sum(dim=1)  # (B, Nj)
    sums = w.sum(dim=2)  # (B, D, Nj)
    expected = (incoming > 0).float()[:, None].expand_as(sums)
    torch.testing.assert_close(sums, expected)
    assert (w[~adj[:, None].expand_as(w)] == 0).all()


def test_softmax_incoming_by_hand():
    scores = torch.tensor([[[[0.0, 1.0], [2.0, 0.0]]]])  # (1, 1, 2, 2)
    adj = torch.tensor([[[False, True], [True, False]]])
    w = softmax_incoming(scores, adj)
    torch.testing.assert_close(w, torch.tensor([[[[0.0, 1.0], [1.0, 0.0]]]]))


def test_film_message_equals_a_h_plus_b_by_hand():
    torch.manual_seed(0)
    c = 3
    layer = PoseMessage(c, hidden=5)
    h = torch.randn(1, 2, c, 2, 2)
    p_ij = torch.randn(1, 2, 2, 9)
    m = layer.messages(h, p_ij, torch.ones(1, h.shape[1], h.shape[1]))  # (1, Ni, Nj, C, 2, 2)
    lin1, lin2 = layer.encode[0], layer.encode[2]
    for i in range(2):
        for j in range(2):
            hidden = torch.relu(lin1.weight @ p_ij[0, i, j] + lin1.bias)
            ab = lin2.weight @ hidden + lin2.bias
            a, b = ab[:c], ab[c:]
            for k in range(c):
                expected = a[k] * h[0, i, k] + b[k] * torch.ones(2, 2)
                torch.testing.assert_close(m[0, i, j, k], expected)
    torch.testing.assert_close(film(h, torch.full((1, 2, c), 2.0), torch.ones(1, 2, c)),
                               2 * h + 1)


def test_mp_message_is_sender_feature():
    h = torch.randn(1, 3, 2, 1, 1)
    m = PlainMessage().messages(h, torch.zeros(1, 3, 3, 9), torch.ones(1, 3, 3))
    for i in range(3):
        for j in range(3):
            assert torch.equal(m[0, i, j], h[0, i])


def test_bandwidth_report():
    cfg = TrainConfig(data=("x",), model="mp-pose", levels=2, image_size=(240, 320),
                      num_classes=11, num_cameras=5)
    bw = bandwidth(cfg)
    assert bw["message_bytes"] == 1280 * 8 * 10 * 4  # C x H/32 x W/32 float32
    assert bw["messages_per_frame"] == 2 * 5 * 4  # L levels x N (N - 1) directed edges
    assert bw["bytes_per_frame"] == bw["message_bytes"] * 40
    assert bw["raw_image_bytes"] == 240 * 320 * 3
    assert bandwidth(cfg.replace(model="baseline"))["bytes_per_frame"] == 0
