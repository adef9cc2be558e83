"""The trajectory decoder with endpoint-risk-combined intention queries (eqs. 4-9, Fig. 3).

Each of the N_dec layers runs two parallel branches:
- trajectory: self-attention over the N_end endpoint queries (eq. 5), cross-attention to E_A
  and to E_M (eq. 6), fused by an MLP (with the target's own token, as MTR does);
- risk (ERQ only): self-attention over the N_risk risk queries, cross-attention to E_R (eq. 7;
  to E_A when the encoder has no risk tokens).
The two are extended to the N_end x N_risk matrix and combined by an MLP (eq. 8); the heads
predict from every cell; averaging over each axis gives the next layer's queries (eq. 9).
Without ERQ the matrix has one column and the decoder is MTR's (static intention queries, no
dynamic map collection, as the paper's Section VI.A).

Query order: cell (i, j) (endpoint i, risk level j) is query q = i * N_risk + j.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from predictor.config import ModelConfig
from predictor.encoder import SceneEncoding
from predictor.features import RISK_CHANNELS, TRAJECTORY_LAYOUT
from predictor.layers import (
    Attention,
    FeedForward,
    KeyMask,
    TrajectoryOutput,
    mlp,
    sine_embedding,
    trajectory_anchor,
)

_MEAN = TRAJECTORY_LAYOUT.indices("mu_x", "mu_y")
HEADS = ("all", "endpoints", "none")
"""What `DecoderLayer.forward` predicts: every head, each query's endpoint only, nothing."""
RISK_EMBEDDING_UNIT = 100.0
"""Risk intentions are embedded in units of 100 (raw scale), so that the sinusoids resolve
the 150..350 gaps between the paper's levels."""


@dataclass(frozen=True)
class LayerPrediction:
    """One decoder layer's predictions for B scenes and Q = N_end x N_risk queries.

    Attributes:
        trajectories: `(B, Q, Tf, len(TRAJECTORY_LAYOUT))`, agent frame.
        logits: `(B, Q)` mode scores (softmax over Q gives the probabilities).
        risk: `(B, Q, Tf, len(RISK_CHANNELS))` the target's future risk channels (APR), or
            None without APR.
    """

    trajectories: torch.Tensor
    logits: torch.Tensor
    risk: torch.Tensor | None


class _CrossBlock(nn.Module):
    """Cross-attention with q = [content, query embedding], k = [E, PE(E)], v = E (eq. 6/7)."""

    def __init__(
        self, d: int, n_heads: int, ff_factor: int, dropout: float, attention_dropout: float
    ) -> None:
        super().__init__()
        self.attn = Attention(2 * d, 2 * d, d, d, n_heads, attention_dropout)
        self.drop = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(d)
        self.ff = FeedForward(d, ff_factor, dropout)

    def forward(
        self,
        content: torch.Tensor,
        embed: torch.Tensor,
        kv: torch.Tensor,
        kv_pe: torch.Tensor,
        kv_mask: KeyMask,
    ) -> torch.Tensor:
        q = torch.cat([content, embed], dim=-1)
        k = torch.cat([kv, kv_pe], dim=-1)
        out: torch.Tensor = self.ff(self.norm(content + self.drop(self.attn(q, k, kv, kv_mask))))
        return out


class _SelfBlock(nn.Module):
    """Self-attention with q = k = Q + T, v = Q (eq. 5)."""

    def __init__(self, d: int, n_heads: int, dropout: float, attention_dropout: float) -> None:
        super().__init__()
        self.attn = Attention(d, d, d, d, n_heads, attention_dropout)
        self.drop = nn.Dropout(dropout)
        self.norm = nn.LayerNorm(d)

    def forward(self, content: torch.Tensor, embed: torch.Tensor) -> torch.Tensor:
        qk = content + embed
        # Every query is valid: no mask to build or apply.
        out: torch.Tensor = self.norm(content + self.drop(self.attn(qk, qk, content, None)))
        return out


@dataclass(frozen=True)
class _Context:
    """The encoder's tokens projected to the decoder's width, with their embeddings."""

    target: torch.Tensor
    agents: torch.Tensor
    agents_pe: torch.Tensor
    agents_mask: KeyMask
    map: torch.Tensor
    map_pe: torch.Tensor
    map_mask: KeyMask
    risk: torch.Tensor
    risk_pe: torch.Tensor
    risk_mask: KeyMask


class DecoderLayer(nn.Module):
    """One layer of Fig. 3 with its prediction heads."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d, h, p = config.d_decoder, config.n_heads, config.dropout
        pa, ff = config.attention_dropout, config.ff_factor
        tf = config.task.future_steps
        self.tf = tf
        self.traj_self = _SelfBlock(d, h, p, pa)
        self.agent_cross = _CrossBlock(d, h, ff, p, pa)
        self.map_cross = _CrossBlock(d, h, ff, p, pa)
        self.traj_fusion = mlp([3 * d, d, d])
        self.erq = config.erq
        if config.erq:
            self.risk_self = _SelfBlock(d, h, p, pa)
            self.risk_cross = _CrossBlock(d, h, ff, p, pa)
            self.combine = mlp([2 * d, d, d])
        self.traj_head = mlp([d, d, tf * len(TRAJECTORY_LAYOUT)])
        self.traj_output = TrajectoryOutput()
        self.score_head = mlp([d, d, 1])
        self.risk_head = mlp([d, d, tf * len(RISK_CHANNELS)]) if config.apr else None

    def forward(
        self,
        q_t: torch.Tensor,
        q_r: torch.Tensor | None,
        t_t: torch.Tensor,
        t_r: torch.Tensor | None,
        ctx: _Context,
        anchor: torch.Tensor,
        heads: str = "all",
        centre: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, LayerPrediction | torch.Tensor | None]:
        """One layer.

        Args:
            q_t: trajectory query content `(B, N_end, D)`.
            q_r: risk query content `(B, N_risk, D)` (None without ERQ).
            t_t: endpoint intention embeddings T^t `(B, N_end, D)`.
            t_r: risk intention embeddings T^r `(B, N_risk, D)` (None without ERQ).
            ctx: the scene context.
            anchor: `(N_end, Tf, 7)` prior paths the trajectory head's output is added to.
            heads: `HEADS`: `all` the prediction heads, `endpoints` only each query's
                predicted endpoint (what the next layer's query centre needs), `none`.
            centre: `(B, N_end, D)` the embedding of each endpoint query's current centre,
                the cross-attention's query position (MTR's dynamic query centre); None:
                `t_t`, the intention points'.

        Returns:
            The combined feature Q_i `(B, N_end, N_risk, D)` and this layer's predictions
            (`all`), the mean endpoint `(B, Q, 2)` of every query (`endpoints`) or None.
        """
        if heads not in HEADS:
            raise ValueError(f"heads must be one of {HEADS}, got {heads!r}")
        s_t = self.traj_self(q_t, t_t)
        where = t_t if centre is None else centre
        c_a = self.agent_cross(s_t, where, ctx.agents, ctx.agents_pe, ctx.agents_mask)
        c_m = self.map_cross(s_t, where, ctx.map, ctx.map_pe, ctx.map_mask)
        target = ctx.target[:, None].expand_as(c_a)
        # Each branch's output carries its intention embedding, so that the cells of the
        # matrix (and the heads) tell the intentions apart from the first layer on, where
        # every query's content is still the same.
        c_t = self.traj_fusion(torch.cat([target, c_a, c_m], dim=-1)) + t_t
        if self.erq:
            assert q_r is not None and t_r is not None
            s_r = self.risk_self(q_r, t_r)
            c_r = self.risk_cross(s_r, t_r, ctx.risk, ctx.risk_pe, ctx.risk_mask) + t_r
            n_end, n_risk = c_t.shape[1], c_r.shape[1]
            ext_t = c_t[:, :, None].expand(-1, -1, n_risk, -1)
            ext_r = c_r[:, None].expand(-1, n_end, -1, -1)
            combined = self.combine(torch.cat([ext_t, ext_r], dim=-1))
        else:
            combined = c_t[:, :, None]
        if heads == "none":
            return combined, None
        b, n_end, n_risk, _ = combined.shape
        if heads == "endpoints":
            ends = self.traj_output.endpoints(self.traj_head, combined, anchor[:, None, -1, _MEAN])
            return combined, ends.view(b, n_end * n_risk, 2)
        flat = combined.reshape(b, n_end * n_risk, -1)
        trajectories = self.traj_output(self.traj_head, combined, anchor[:, None])
        trajectories = trajectories.view(b, n_end * n_risk, self.tf, -1)
        logits = self.score_head(flat)[..., 0]
        risk = None
        if self.risk_head is not None:
            risk = self.risk_head(flat).view(b, n_end * n_risk, self.tf, len(RISK_CHANNELS))
        return combined, LayerPrediction(trajectories, logits, risk)


class IntentionDecoder(nn.Module):
    """The N_dec decoder layers with their intention queries."""

    intention_points: torch.Tensor
    risk_levels: torch.Tensor
    future_times: torch.Tensor

    def __init__(self, config: ModelConfig, intention_points: torch.Tensor) -> None:
        super().__init__()
        if intention_points.shape != (config.n_end, 2):
            raise ValueError(
                f"intention points must be ({config.n_end}, 2) for n_end = {config.n_end}, "
                f"got {tuple(intention_points.shape)}"
            )
        d_in, d = config.d_encoder, config.d_decoder
        self.config = config
        # Fixed by the data (k-means) and the config; saved with the checkpoint's JSON.
        self.register_buffer(
            "intention_points", intention_points.detach().float().clone(), persistent=False
        )
        self.register_buffer(
            "risk_levels", torch.tensor(config.risk_levels, dtype=torch.float32), persistent=False
        )
        self.register_buffer(
            "future_times",
            torch.tensor(config.task.future_times, dtype=torch.float32),
            persistent=False,
        )
        self.in_agents = mlp([d_in, d, d])
        self.in_map = mlp([d_in, d, d])
        self.in_risk = mlp([d_in, d, d]) if config.rse else None
        self.endpoint_embed = mlp([d, d, d])
        self.risk_embed = mlp([d, d, d]) if config.erq else None
        self.layers = nn.ModuleList(DecoderLayer(config) for _ in range(config.n_decoder_layers))

    def _context(self, enc: SceneEncoding) -> _Context:
        d = self.config.d_decoder
        agents = self.in_agents(enc.agents) * enc.agents_valid[..., None]
        agents_pe = sine_embedding(enc.agents_pos, d)
        agents_mask = KeyMask.of(enc.agents_valid, enc.agents.dtype)
        if enc.risk is not None and self.in_risk is not None:
            risk = self.in_risk(enc.risk) * enc.agents_valid[..., None]
        else:
            risk = agents
        return _Context(
            target=agents[:, 0],
            agents=agents,
            agents_pe=agents_pe,
            agents_mask=agents_mask,
            map=self.in_map(enc.map) * enc.map_valid[..., None],
            map_pe=sine_embedding(enc.map_pos, d),
            map_mask=KeyMask.of(enc.map_valid, enc.map.dtype),
            risk=risk,
            risk_pe=agents_pe,
            risk_mask=agents_mask,
        )

    def anchor(self) -> torch.Tensor:
        """The prior paths `(N_end, Tf, 7)` the trajectory heads predict residuals on.

        Per endpoint intention, the straight constant-speed path from the origin to it
        (`predictor.layers.trajectory_anchor`).
        """
        t = self.future_times
        fraction = (t / t[-1])[None, :, None]
        position = self.intention_points[:, None] * fraction
        velocity = (self.intention_points / t[-1])[:, None].expand_as(position)
        return trajectory_anchor(position, velocity)

    def forward(self, enc: SceneEncoding, every_layer: bool = True) -> list[LayerPrediction]:
        """Every layer's predictions (the last is the model's output).

        Args:
            enc: the scene encoding.
            every_layer: False: only the last layer's predictions are returned (inference:
                the earlier ones feed only the training loss); the earlier layers' heads run
                only where `query_centre_update` needs their endpoints.
        """
        ctx = self._context(enc)
        b, d = ctx.agents.shape[0], self.config.d_decoder
        t_t = self.endpoint_embed(sine_embedding(self.intention_points, d))[None].expand(b, -1, -1)
        q_t = torch.zeros_like(t_t)
        t_r: torch.Tensor | None = None
        q_r: torch.Tensor | None = None
        if self.risk_embed is not None:
            levels = (self.risk_levels / RISK_EMBEDDING_UNIT)[:, None]
            t_r = self.risk_embed(sine_embedding(levels, d))[None].expand(b, -1, -1)
            q_r = torch.zeros_like(t_r)
        anchor = self.anchor()
        out = []
        last = len(self.layers) - 1
        update = self.config.query_centre_update
        centre: torch.Tensor | None = None
        for i, layer in enumerate(self.layers):
            heads = "all" if every_layer or i == last else "endpoints" if update else "none"
            combined, prediction = layer(q_t, q_r, t_t, t_r, ctx, anchor, heads, centre)
            if isinstance(prediction, LayerPrediction):
                out.append(prediction)
            if update and prediction is not None and i < last:
                # The next layer looks round where this one predicts each endpoint query to
                # end: the mean endpoint of its N_risk cells (q = i * N_risk + j).
                ends = (
                    prediction.trajectories[:, :, -1][..., _MEAN]
                    if isinstance(prediction, LayerPrediction)
                    else prediction
                )
                ends = ends.view(b, -1, self.config.n_risk, 2).mean(dim=2)
                centre = self.endpoint_embed(sine_embedding(ends, d))
            q_t = combined.mean(dim=2)
            if q_r is not None:
                q_r = combined.mean(dim=1)
        return out
