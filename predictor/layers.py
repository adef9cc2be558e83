"""Building blocks: MLPs, sinusoidal position embeddings, attention, PointNet polyline encoder.

Pure PyTorch, no device assumptions: everything runs where its inputs are.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional

from predictor.features import (
    TRAJECTORY_LAYOUT,
    TRAJECTORY_OUTPUT_SCALE,
    TRAJECTORY_PRIOR_LOG_STD,
)


def mlp(dims: Sequence[int], final_activation: bool = False) -> nn.Sequential:
    """Linear layers through `dims` (`dims[0]` in, `dims[-1]` out), LayerNorm + ReLU between.

    Args:
        dims: layer widths, at least two.
        final_activation: also normalise and activate the last layer's output.
    """
    if len(dims) < 2:
        raise ValueError(f"mlp needs at least an input and an output width, got {dims}")
    layers: list[nn.Module] = []
    for i, (d_in, d_out) in enumerate(itertools.pairwise(dims)):
        layers.append(nn.Linear(d_in, d_out))
        if i < len(dims) - 2 or final_activation:
            layers += [nn.LayerNorm(d_out), nn.ReLU()]
    return nn.Sequential(*layers)


def sine_embedding(values: torch.Tensor, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding of coordinates, as MTR's `gen_sineembed_for_position`.

    Args:
        values: `(..., C)` coordinates (e.g. positions in m, C = 2).
        dim: output width, divisible by 2 * C.
        temperature: the longest wavelength's scale.

    Returns:
        `(..., dim)`: per coordinate `dim / C` channels of interleaved sin and cos of
        2 pi value / temperature^(2i / (dim / C)).
    """
    n_coords = values.shape[-1]
    if dim % (2 * n_coords):
        raise ValueError(f"sine_embedding: dim {dim} is not divisible by 2 x {n_coords}")
    per = dim // n_coords
    i = torch.arange(per // 2, dtype=values.dtype, device=values.device)
    freq = temperature ** (2.0 * i / per)
    angle = values[..., None] * (2.0 * math.pi) / freq  # (..., C, per / 2)
    emb = torch.stack([angle.sin(), angle.cos()], dim=-1).flatten(-2)  # (..., C, per)
    return emb.flatten(-2)


class Attention(nn.Module):
    """Multi-head scaled dot-product attention with separate query, key and value widths.

    Queries and keys may be wider than the output (MTR concatenates content and position
    embeddings for cross-attention); each is projected to `d_model`.
    """

    def __init__(
        self, d_query: int, d_key: int, d_value: int, d_model: int, n_heads: int, dropout: float
    ) -> None:
        super().__init__()
        if d_model % n_heads:
            raise ValueError(f"Attention: d_model {d_model} not divisible by {n_heads} heads")
        self.n_heads = n_heads
        self.dropout = dropout
        # scaled_dot_product_attention's own default, given as a number: an exported graph
        # would compute it from the tensors' shapes in every call.
        self.scale = 1.0 / math.sqrt(d_model // n_heads)
        self.q_proj = nn.Linear(d_query, d_model)
        self.k_proj = nn.Linear(d_key, d_model)
        self.v_proj = nn.Linear(d_value, d_model)
        self.out_proj = nn.Linear(d_model, d_model)

    def forward(
        self,
        query: torch.Tensor,
        key: torch.Tensor,
        value: torch.Tensor,
        mask: KeyMask | None,
    ) -> torch.Tensor:
        """Attend.

        Args:
            query: `(B, L, d_query)`.
            key: `(B, S, d_key)`.
            value: `(B, S, d_value)`.
            mask: the padding keys (`KeyMask.of` the `(B, S)` valid flags); a row with no
                valid key gives 0. None: every key is valid.

        Returns:
            `(B, L, d_model)`.
        """
        b, n_q, _ = query.shape
        n_k = key.shape[1]
        h = self.n_heads

        def heads(x: torch.Tensor, n: int) -> torch.Tensor:
            return x.view(b, n, h, -1).transpose(1, 2)

        q = heads(self.q_proj(query), n_q)
        k = heads(self.k_proj(key), n_k)
        v = heads(self.v_proj(value), n_k)
        out = functional.scaled_dot_product_attention(
            q,
            k,
            v,
            attn_mask=None if mask is None else mask.bias,
            dropout_p=self.dropout if self.training else 0.0,
            scale=self.scale,
        )
        projected: torch.Tensor = self.out_proj(out.transpose(1, 2).reshape(b, n_q, -1))
        return projected if mask is None else projected * mask.keep


MASKED_SCORE = -1e9
"""The attention score added for a padding key: its weight is exactly 0 next to any valid key
(exp underflows), and a row of padding alone stays finite (every key alike, no NaN)."""


@dataclass(frozen=True)
class KeyMask:
    """The padding keys of a key set as `Attention` applies them (B rows of S keys).

    Made once per key set and shared by every layer and head attending to it: as a boolean
    mask each attention turned it into scores and guarded the rows of padding alone against
    NaN (in ONNX Runtime two passes over the whole score tensor each time).

    Attributes:
        bias: `(B, 1, 1, S)` added to the scores: 0 for a valid key, `MASKED_SCORE` for
            padding.
        keep: `(B, 1, 1)` 1 where the row has a valid key, 0 where it has none (its output
            is zeroed).
    """

    bias: torch.Tensor
    keep: torch.Tensor

    @staticmethod
    def of(valid: torch.Tensor, dtype: torch.dtype = torch.float32) -> KeyMask:
        """The mask of `(B, S)` bool valid flags, in `dtype`."""
        zero = torch.zeros((), dtype=dtype, device=valid.device)
        # In a half-precision dtype -1e9 would be -inf, and a row of padding alone NaN.
        masked = max(MASKED_SCORE, torch.finfo(dtype).min)
        bias = torch.where(valid, zero, torch.full_like(zero, masked))
        return KeyMask(bias[:, None, None, :], valid.any(dim=-1).to(dtype)[:, None, None])


class FeedForward(nn.Module):
    """Position-wise two-layer feed-forward block with a residual and a LayerNorm (post-norm)."""

    def __init__(self, d_model: int, ff_factor: int, dropout: float) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(d_model, ff_factor * d_model),
            nn.ReLU(),
            nn.Dropout(dropout),
            nn.Linear(ff_factor * d_model, d_model),
        )
        self.drop = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(d_model)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """`(..., d_model)` to `(..., d_model)`."""
        out: torch.Tensor = self.norm(x + self.drop(self.net(x)))
        return out


class PolylineEncoder(nn.Module):
    """PointNet over the points of each polyline (MTR's `PointNetPolylineEncoder`).

    MLP on the valid points, max-pool, concatenate the pooled feature back onto every point,
    a second MLP, max-pool, output MLP. Polylines without a valid point encode to 0.

    Computed on the valid points only (most points are padding), and without forming the
    concatenation: the second MLP's first layer is split into the point part and the pooled
    part, the latter applied once per polyline. Both MLPs end in a ReLU, so their outputs are
    >= 0 and a max-pool into zeros equals the max over the valid points.

    The inputs' scaling (`input_scale`) and, with `valid_flag`, the input that is the
    point's valid flag (the last of `d_in`, 1 on every point the MLP sees) are folded into
    the first layer's weights and bias: the same function, without an elementwise pass over
    every point and a concatenation.

    Args:
        d_in: input features per point (the valid flag included).
        d_hidden: width of both MLPs.
        d_out: output width.
        n_layers: layers of each MLP.
        input_scale: `(d_in,)` factors the inputs are multiplied by first (None: 1).
        valid_flag: the last input is the valid flag, which `forward` does not take.
    """

    input_scale: torch.Tensor

    def __init__(
        self,
        d_in: int,
        d_hidden: int,
        d_out: int,
        n_layers: int,
        input_scale: torch.Tensor | None = None,
        valid_flag: bool = False,
    ) -> None:
        super().__init__()
        self.pre = mlp([d_in] + [d_hidden] * n_layers, final_activation=True)
        self.post = mlp([2 * d_hidden] + [d_hidden] * n_layers, final_activation=True)
        self.out = mlp([d_hidden, d_hidden, d_out])
        self.d_hidden = d_hidden
        self.d_out = d_out
        self.valid_flag = valid_flag
        scale = torch.ones(d_in) if input_scale is None else input_scale.detach().float()
        if scale.shape != (d_in,):
            raise ValueError(f"input_scale must be ({d_in},), got {tuple(scale.shape)}")
        self.register_buffer("input_scale", scale.clone(), persistent=False)

    def forward(self, points: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Encode.

        Args:
            points: `(B, K, P, F)` point features of K polylines of P points, unscaled;
                F = d_in, or d_in - 1 with `valid_flag`.
            valid: `(B, K, P)` bool.

        Returns:
            `(B, K, d_out)`.
        """
        b, k, p = valid.shape
        h = self.d_hidden
        where = valid.reshape(-1).nonzero().squeeze(1)  # (n,) flat point indices
        polyline = where // p  # (n,) flat polyline index in B * K
        first = self.pre[0]
        assert isinstance(first, nn.Linear)
        weight: torch.Tensor = first.weight * self.input_scale
        bias: torch.Tensor = first.bias
        if self.valid_flag:
            weight, bias = weight[:, :-1], bias + weight[:, -1]
        x = functional.linear(points.reshape(b * k * p, -1)[where], weight, bias)
        x = self.pre[1:](x)  # (n, H), >= 0
        pooled = _max_pool(x, where, b * k, p)
        first = self.post[0]
        assert isinstance(first, nn.Linear)
        y = functional.linear(x, first.weight[:, :h]) + functional.linear(
            pooled, first.weight[:, h:], first.bias
        ).index_select(0, polyline)
        y = self.post[1:](y)  # (n, H), >= 0
        pooled = _max_pool(y, where, b * k, p)
        # Every polyline through the output MLP (a quarter of them are padding: cheaper than
        # picking the others out and scattering them back), the padding zeroed.
        encoded = valid.any(dim=-1).reshape(-1, 1).to(pooled.dtype)
        out: torch.Tensor = self.out(pooled) * encoded
        return out.view(b, k, self.d_out)


def _max_pool(x: torch.Tensor, where: torch.Tensor, n_groups: int, size: int) -> torch.Tensor:
    """Per group of `size` points the elementwise max of its rows of `x`: `(n_groups, D)`.

    `x` `(n, D)` (all >= 0) holds the points at the flat indices `where` `(n,)` of
    `n_groups * size`; the other points count as 0, so a group without a row gives 0. The
    rows are copied into the zeros of every point and reduced group by group: the same
    maxima as a scatter-max, at a fraction of its cost (an element-wise scatter, in PyTorch
    and still more in ONNX Runtime). With gradients, `_MaxPool` gives them.
    """
    if torch.is_grad_enabled() and x.requires_grad:
        pooled: torch.Tensor = _MaxPool.apply(x, where, n_groups, size)  # type: ignore[no-untyped-call]
        return pooled
    return _dense_max(x, where, n_groups, size)


def _dense_max(x: torch.Tensor, where: torch.Tensor, n_groups: int, size: int) -> torch.Tensor:
    """`_max_pool`'s maxima (no gradient of its own)."""
    dense = x.new_zeros((n_groups * size, x.shape[1])).index_copy(0, where, x)
    return dense.view(n_groups, size, x.shape[1]).amax(dim=1)


class _MaxPool(torch.autograd.Function):
    """`_max_pool` with the gradient of `amax` computed on the `n` rows, not on every point.

    Autograd's own went back through the dense `(n_groups * size, D)` copy (a comparison,
    a division and a gather over every padded point): a fifth of a training step. The
    gradient is amax's: a group's gradient split evenly over the rows equal to its maximum.
    Where the maximum is 0 amax also counts the padded points, and this does not; those rows
    hold a ReLU's zeros, whose own gradient is 0 whatever arrives, so every parameter's
    gradient is amax's.
    """

    @staticmethod
    def forward(  # type: ignore[override]
        ctx: torch.autograd.function.FunctionCtx,
        x: torch.Tensor,
        where: torch.Tensor,
        n_groups: int,
        size: int,
    ) -> torch.Tensor:
        group = where // size
        # The same maxima as `_dense_max` (zeros included), without the dense copy: in
        # PyTorch a scatter-max is the cheaper of the two (0.3 against 1.1 ms for 12,000
        # points of 64), in an exported graph the dearer, and this is never exported.
        index = group[:, None].expand_as(x)
        pooled = x.new_zeros((n_groups, x.shape[1])).scatter_reduce_(0, index, x, "amax")
        ctx.save_for_backward(x, pooled, group)
        return pooled

    @staticmethod
    def backward(  # type: ignore[override]
        ctx: torch.autograd.function.FunctionCtx, grad: torch.Tensor
    ) -> tuple[torch.Tensor, None, None, None]:
        x, pooled, group = ctx.saved_tensors  # type: ignore[attr-defined]
        at_max = (x == pooled.index_select(0, group)).to(x.dtype)  # (n, D)
        ties = torch.zeros_like(pooled).index_add_(0, group, at_max).clamp_min_(1.0)
        return (grad / ties).index_select(0, group) * at_max, None, None, None


class EncoderLayer(nn.Module):
    """Self-attention layer of eq. 3: q = k = E + PE, v = E; residual, LayerNorm, FFN.

    `dropout` on the attention output and in the FFN, `attention_dropout` on the weights.
    """

    def __init__(
        self,
        d_model: int,
        n_heads: int,
        ff_factor: int,
        dropout: float,
        attention_dropout: float,
    ) -> None:
        super().__init__()
        self.attn = Attention(d_model, d_model, d_model, d_model, n_heads, attention_dropout)
        self.drop = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(d_model)
        self.ff = FeedForward(d_model, ff_factor, dropout)

    def forward(self, x: torch.Tensor, pos: torch.Tensor, mask: KeyMask) -> torch.Tensor:
        """`x`, `pos` `(B, S, D)`, `mask` the padding tokens -> `(B, S, D)`."""
        qk = x + pos
        x = self.norm(x + self.drop(self.attn(qk, qk, x, mask)))
        out: torch.Tensor = self.ff(x)
        return out


def trajectory_anchor(position: torch.Tensor, velocity: torch.Tensor) -> torch.Tensor:
    """An additive anchor for predicted trajectories `(..., Tf, len(TRAJECTORY_LAYOUT))`.

    The heads predict residuals on a fixed prior path: the anchor holds `position`
    `(..., Tf, 2)` in the mean fields and `velocity` `(..., Tf, 2)` in the velocity fields,
    0 elsewhere. Positions reach 100+ m in 5 s; from a zero start the NLL first inflates the
    standard deviations and the means crawl, so a prior path conditions training.
    """
    # Stacked, not assigned into zeros: a traced assignment drops the value's leading
    # dimensions of size 1 with constant sizes (`predictor.runtime` exports `final_layer`).
    zero = position.new_zeros(position.shape[:-1])
    fields = {"mu_x": position[..., 0], "mu_y": position[..., 1]}
    fields |= {"vx": velocity[..., 0], "vy": velocity[..., 1]}
    return torch.stack([fields.get(f, zero) for f in TRAJECTORY_LAYOUT.fields], dim=-1)


_MEAN_FIELDS = TRAJECTORY_LAYOUT.indices("mu_x", "mu_y")


class TrajectoryOutput(nn.Module):
    """A trajectory head's output `(..., Tf * 7)` to trajectories: anchor + raw x scale + prior.

    The scale is `TRAJECTORY_OUTPUT_SCALE`; the prior adds `TRAJECTORY_PRIOR_LOG_STD` to the
    log-std fields. The anchor comes from `trajectory_anchor`. The scale and the prior are
    folded into the head's last linear layer (its rows scaled, its bias scaled and shifted):
    the same function to rounding, without two broadcasts over a trailing axis of 7 fields
    per point (in ONNX Runtime each cost as much as the 350-wide layer itself). Only the
    rows asked for are computed (the endpoints alone, where that is all that is needed).
    """

    scale: torch.Tensor
    prior: torch.Tensor

    def __init__(self) -> None:
        super().__init__()
        scale = [TRAJECTORY_OUTPUT_SCALE[f] for f in TRAJECTORY_LAYOUT.fields]
        prior = [
            TRAJECTORY_PRIOR_LOG_STD if f.startswith("log_std") else 0.0
            for f in TRAJECTORY_LAYOUT.fields
        ]
        self.register_buffer("scale", torch.tensor(scale), persistent=False)
        self.register_buffer("prior", torch.tensor(prior), persistent=False)

    def forward(self, head: nn.Sequential, x: torch.Tensor, anchor: torch.Tensor) -> torch.Tensor:
        """Trajectories `(..., Tf, 7)` of `head` (an `mlp` ending in a Linear to Tf * 7).

        Args:
            head: the trajectory head.
            x: `(..., D)` its input features.
            anchor: broadcasts to `(..., Tf, 7)`.
        """
        hidden, weight, bias = self._folded(head, x)
        raw = functional.linear(hidden, weight, bias)
        return raw.view(*raw.shape[:-1], -1, len(TRAJECTORY_LAYOUT)) + anchor

    def endpoints(self, head: nn.Sequential, x: torch.Tensor, anchor: torch.Tensor) -> torch.Tensor:
        """The mean (x, y) at the last step `(..., 2)`: `forward(...)[..., -1, mu_x/mu_y]`.

        Only those two rows of the last layer are computed. `anchor` broadcasts to
        `(..., 2)`: the anchor's mean at the last step.
        """
        hidden, weight, bias = self._folded(head, x)
        rows = [weight.shape[0] - len(TRAJECTORY_LAYOUT) + i for i in _MEAN_FIELDS]
        return functional.linear(hidden, weight[rows], bias[rows]) + anchor

    def _folded(
        self, head: nn.Sequential, x: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """`head`'s hidden features of `x` and its last layer with the scale and prior in it."""
        last = head[-1]
        assert isinstance(last, nn.Linear)
        steps = last.out_features // len(TRAJECTORY_LAYOUT)
        scale, prior = self.scale.repeat(steps), self.prior.repeat(steps)
        hidden = head[:-1](x)
        return hidden, last.weight * scale[:, None], last.bias * scale + prior
