r"""Message passing between robots (paper, Sec. III-B to III-D).

Node features are ``h`` of shape (B, N, C, h, w): B frames, N robots, a C x h x w feature map
each. ``adjacency[b, i, j]`` is True when robot i sends to robot j (no self-loops). Every layer
computes messages :math:`m_{ij}` on the edges and updates each node by the mean of what comes
in (eq. 9):

.. math::
    h_j^{l+1} = \frac{1}{|\mathcal{N}(j)|} \sum_{i \in \mathcal{N}(j)} m_{ij}^l

**A robot with no neighbours** (possible with ``--comm-range``) receives nothing: the empty
mean is taken as **zeros**, so its decoder sees ``[h^0 || 0]`` and it falls back to its own
encoding; no NaN, no division by zero.

Each level has its own parameters (the paper writes :math:`a_{ij}^l, b_{ij}^l`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

#: Slope of the LeakyReLU on attention scores (GAT's value; the paper gives none).
LEAKY_SLOPE = 0.2
#: Dimension of the relative pose p_ij (3 translation + 6 rotation, eq. 2).
POSE_DIM = 9


def mean_aggregate(messages: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
    r"""Mean of the messages arriving at each node (eq. 9); zeros where none arrive.

    .. math::
        h_j = \frac{1}{\max(1, \sum_i A_{ij})} \sum_i A_{ij}\, m_{ij}

    Shapes:
        messages (B, N_i, N_j, C, h, w), adjacency (B, N, N) bool -> (B, N_j, C, h, w).
    """
    a = adjacency.to(messages.dtype)  # (B, N, N)
    degree = a.sum(dim=1).clamp(min=1.0)  # (B, N_j): incoming edges, 1 where none (sum is 0)
    weights = a / degree[:, None, :]  # (B, N_i, N_j)
    return torch.einsum("bij,bijchw->bjchw", weights, messages)


def film(h: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    r"""Feature-wise affine modulation (FiLM, eq. 4): :math:`(m)_k = a_k (h)_k + b_k \mathbf{1}`.

    Shapes:
        h (..., C, h, w), a (..., C), b (..., C) -> (..., C, h, w).
    """
    return a[..., None, None] * h + b[..., None, None]


def softmax_incoming(scores: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
    r"""Softmax over the edges coming into each node j (eq. 5): :math:`\mathrm{Softmax}_i`.

    Non-edges get weight 0; a node with no incoming edge gets all zeros.

    Shapes:
        scores (B, D, N_i, N_j), adjacency (B, N_i, N_j) bool -> (B, D, N_i, N_j), each column
        ``[:, d, :, j]`` sums to 1 (or 0 without incoming edges).
    """
    mask = adjacency[:, None]  # (B, 1, N_i, N_j)
    # A finite fill keeps a column without edges finite (uniform), so no NaN reaches backward.
    filled = scores.masked_fill(~mask, torch.finfo(scores.dtype).min)
    return torch.where(mask, torch.softmax(filled, dim=2), torch.zeros_like(scores))


def pairs(h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``h_i`` and ``h_j`` broadcast over every ordered pair.

    Shapes:
        h (B, N, C, h, w) -> two views (B, N_i, N_j, C, h, w).
    """
    b, n = h.shape[:2]
    h_i = h[:, :, None].expand(b, n, n, *h.shape[2:])
    h_j = h[:, None, :].expand(b, n, n, *h.shape[2:])
    return h_i, h_j


class PlainMessage(nn.Module):
    r"""``mp``: the message is the sender's feature, :math:`m_{ij}^l = h_i^l`.

    .. math::
        h_j^{l+1} = \frac{1}{|\mathcal{N}(j)|} \sum_{i \in \mathcal{N}(j)} h_i^l

    Shapes:
        h (B, N, C, h, w), p_ij (B, N, N, 9) (unused), adjacency (B, N, N) -> (B, N, C, h, w).
    """

    def messages(self, h: torch.Tensor, p_ij: torch.Tensor,
                 adjacency: torch.Tensor) -> torch.Tensor:
        """Shapes: -> (B, N_i, N_j, C, h, w)."""
        return pairs(h)[0]

    def forward(self, h: torch.Tensor, p_ij: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        return mean_aggregate(self.messages(h, p_ij, adjacency), adjacency)


class PoseMessage(nn.Module):
    r"""``mp-pose``: spatial encoding of the relative pose by FiLM (eq. 3-4).

    .. math::
        (a_{ij}, b_{ij}) = W_2\, \mathrm{ReLU}(W_1 p_{ij} + c_1) + c_2, \qquad
        (m_{ij}^l)_k = (a_{ij})_k (h_i^l)_k + (b_{ij})_k \mathbf{1}^{h \times w}

    Args:
        channels: C.
        hidden: width of the first fully connected layer.

    Shapes:
        h (B, N, C, h, w), p_ij (B, N, N, 9), adjacency (B, N, N) -> (B, N, C, h, w).
    """

    def __init__(self, channels: int, hidden: int = 128) -> None:
        super().__init__()
        self.channels = channels
        self.encode = nn.Sequential(
            nn.Linear(POSE_DIM, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 2 * channels)
        )

    def film_params(self, p_ij: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Shapes: p_ij (B, N, N, 9) -> a, b each (B, N, N, C)."""
        a, b = self.encode(p_ij).split(self.channels, dim=-1)
        return a, b

    def messages(self, h: torch.Tensor, p_ij: torch.Tensor,
                 adjacency: torch.Tensor) -> torch.Tensor:
        """Shapes: -> (B, N_i, N_j, C, h, w)."""
        a, b = self.film_params(p_ij)
        return film(pairs(h)[0], a, b)

    def forward(self, h: torch.Tensor, p_ij: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        return mean_aggregate(self.messages(h, p_ij, adjacency), adjacency)


class AttentionScore(nn.Module):
    r"""One head's transform :math:`\mathrm{F}^d`: ``[h_i || h_j]`` -> a scalar (Sec. IV).

    Two conv layers reduce the 2C channels of the concatenated map to 2C/8 (a 1x1 conv to
    2C/4, then a 3x3 conv to 2C/8, ReLU after each); the map is flattened and one fully
    connected layer gives the score. The paper says "reduce the dimension of the feature map to
    1/8 of the original size"; we read it as channels, since at H/32 the map is often only
    4 x 5 and cannot shrink 8 times in space.

    Shapes:
        x (E, 2C, h, w) -> (E,).
    """

    def __init__(self, channels: int, size: tuple[int, int]) -> None:
        super().__init__()
        mid, out = max(1, 2 * channels // 4), max(1, 2 * channels // 8)
        self.conv = nn.Sequential(
            nn.Conv2d(2 * channels, mid, 1), nn.ReLU(inplace=True),
            nn.Conv2d(mid, out, 3, padding=1), nn.ReLU(inplace=True),
        )
        self.fc = nn.Linear(out * size[0] * size[1], 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(x).flatten(1))[:, 0]


class AttentionMessage(nn.Module):
    r"""``mp-att``: dynamic cross attention with D heads (eq. 5-8).

    .. math::
        \alpha_{ij}^d = \mathrm{LeakyReLU}\big(\mathrm{F}^d [h_i^l \| h_j^l]\big), \qquad
        m_{ij}^l = \frac{1}{D} \sum_{d=1}^{D} \mathrm{Softmax}_i(\alpha_{ij}^d)\, h_i^l

    followed by the mean over incoming edges (eq. 9), as the paper writes it (so a node's
    update is :math:`\frac{1}{|\mathcal{N}(j)|}\sum_i \bar{s}_{ij} h_i`).

    Args:
        channels: C.
        size: (h, w) of the node feature (the score's fully connected layer depends on it).
        heads: D.

    Shapes:
        h (B, N, C, h, w), p_ij (unused), adjacency (B, N, N) -> (B, N, C, h, w).
    """

    def __init__(self, channels: int, size: tuple[int, int], heads: int = 2) -> None:
        super().__init__()
        self.heads = nn.ModuleList(AttentionScore(channels, size) for _ in range(heads))

    def attention(self, h: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        """Softmax-normalised attention of every head.

        Shapes:
            h (B, N, C, h, w), adjacency (B, N, N) -> (B, D, N_i, N_j).
        """
        b, n = h.shape[:2]
        h_i, h_j = pairs(h)
        x = torch.cat([h_i, h_j], dim=3).flatten(0, 2)  # (B*N*N, 2C, h, w)
        scores = torch.stack([head(x) for head in self.heads], dim=1)  # (B*N*N, D)
        scores = F.leaky_relu(scores, LEAKY_SLOPE).view(b, n, n, -1).permute(0, 3, 1, 2)
        return softmax_incoming(scores, adjacency)  # (B, D, N_i, N_j)

    def messages(self, h: torch.Tensor, p_ij: torch.Tensor,
                 adjacency: torch.Tensor) -> torch.Tensor:
        """Shapes: -> (B, N_i, N_j, C, h, w)."""
        weight = self.attention(h, adjacency).mean(dim=1)  # (B, N_i, N_j): mean over heads
        return weight[..., None, None, None] * pairs(h)[0]

    def forward(self, h: torch.Tensor, p_ij: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        return mean_aggregate(self.messages(h, p_ij, adjacency), adjacency)


class ConcatMixer(nn.Module):
    r"""``baseline-mp``'s fusion: robots' features concatenated in robot order, no graph.

    Each robot's feature is reduced to C/8 channels (shared 1x1 conv), the N reductions are
    concatenated in index order and mixed by one 1x1 conv with a weight per (slot, slot) pair,
    then each robot's slot is expanded back to C:

    .. math::
        r_i = W_r h_i, \quad z = \mathrm{ReLU}(W_z [r_1 \| \dots \| r_N]), \quad
        g_j = W_e z_j

    The mixing weights belong to positions, not to relations, so the output is **not**
    permutation-equivariant and cannot learn correspondences (the paper's point).

    Shapes:
        h (B, N, C, h, w) -> (B, N, C, h, w).
    """

    def __init__(self, channels: int, num_robots: int) -> None:
        super().__init__()
        r = max(1, channels // 8)
        self.num_robots = num_robots
        self.reduce = nn.Conv2d(channels, r, 1)
        self.mix = nn.Conv2d(num_robots * r, num_robots * r, 1)
        self.expand = nn.Conv2d(r, channels, 1)

    def forward(self, h: torch.Tensor, p_ij: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
        b, n, c, hh, ww = h.shape
        # reshape, not view: under channels_last the (B*N, r) -> (B, N*r) merge needs a copy
        r = self.reduce(h.flatten(0, 1)).reshape(b, -1, hh, ww)  # (B, N*r, h, w), robot order
        z = torch.relu(self.mix(r)).reshape(b * n, -1, hh, ww)  # (B*N, r, h, w)
        return self.expand(z).reshape(b, n, c, hh, ww)
