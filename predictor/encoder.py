"""The scene encoder (the paper's Fig. 2c and eq. 3) and the dense future head.

Three PointNet polyline encoders turn agent histories, map polylines and risk histories into
tokens F_A, F_M, F_R; a Transformer encoder with sinusoidal position encodings of the tokens'
positions mixes them; the output is divided back into E_A, E_M, E_R. Without RSE there are no
risk tokens (MTR's encoder). The dense future head then predicts every agent's future from
E_A and fuses it back into E_A, as MTR does.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from predictor.config import ModelConfig
from predictor.features import (
    AGENT_LAYOUT,
    MAP_LAYOUT,
    RISK_LAYOUT,
    TRAJECTORY_LAYOUT,
    FieldLayout,
)
from predictor.layers import (
    EncoderLayer,
    KeyMask,
    PolylineEncoder,
    TrajectoryOutput,
    mlp,
    sine_embedding,
    trajectory_anchor,
)
from predictor.samples import Batch

SCENE_FIELDS = ("agents", "agents_valid", "risk", "map", "map_valid")
"""The `Batch` fields the encoder reads, in the order of `SceneEncoder.encode`'s arguments."""


def scene_tensors(batch: Batch) -> tuple[torch.Tensor, ...]:
    """The batch's `SCENE_FIELDS`, in that order: `SceneEncoder.encode`'s arguments."""
    return tuple(getattr(batch, name) for name in SCENE_FIELDS)


@dataclass(frozen=True)
class SceneEncoding:
    """The encoder's output for a batch of B scenes (N agents, M polylines, D = d_encoder).

    Attributes:
        agents: E_A `(B, N, D)` (after the dense-future fusion).
        agents_pos: token positions `(B, N, 2)` (m): each agent's last observed position.
        agents_valid: `(B, N)` the agent is observed in the history.
        map: E_M `(B, M, D)`.
        map_pos: `(B, M, 2)`: the mean of each polyline's points.
        map_valid: `(B, M)`.
        risk: E_R `(B, N, D)`, or None without RSE.
        dense_future: `(B, N, Tf, 7)` each agent's future (`TRAJECTORY_LAYOUT`).
    """

    agents: torch.Tensor
    agents_pos: torch.Tensor
    agents_valid: torch.Tensor
    map: torch.Tensor
    map_pos: torch.Tensor
    map_valid: torch.Tensor
    risk: torch.Tensor | None
    dense_future: torch.Tensor


def agent_positions(agents: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Last observed (x, y) of each agent `(B, N, 2)` from features `(B, N, Th, F)`."""
    xy = agents[..., AGENT_LAYOUT.indices("x", "y")]
    steps = torch.arange(valid.shape[-1], device=valid.device)
    last = torch.where(valid, steps, -1).max(dim=-1).values.clamp_min(0)
    picked = torch.gather(xy, 2, last[..., None, None].expand(-1, -1, 1, 2))[:, :, 0]
    return picked * valid.any(dim=-1, keepdim=True)


def polyline_centres(points: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean (x, y) of the valid points of each polyline `(B, M, 2)`."""
    xy = points[..., MAP_LAYOUT.indices("x", "y")] * valid[..., None]
    count = valid.sum(dim=-1, keepdim=True).clamp_min(1)
    return xy.sum(dim=2) / count


_FUSED = TRAJECTORY_LAYOUT.indices("mu_x", "mu_y", "vx", "vy")


def _scale(layout: FieldLayout, *extra: torch.Tensor) -> torch.Tensor:
    """The factors that bring `layout`'s inputs to about unit scale, then `extra`'s."""
    return torch.cat([torch.from_numpy(layout.inverse_scales()), *extra])


class SceneEncoder(nn.Module):
    """PolyEnc for agents, map and (with RSE) risk, the Transformer encoder, the dense head."""

    future_times: torch.Tensor

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        d, n = config.d_encoder, config.polyline_layers
        self.config = config
        # Inputs enter at about unit scale (`FieldLayout.scales`); the agents' and the risk's
        # last input is the point's valid flag.
        flag = torch.ones(1)
        self.agent_encoder = PolylineEncoder(
            len(AGENT_LAYOUT) + 1, d, d, n, _scale(AGENT_LAYOUT, flag), valid_flag=True
        )
        self.map_encoder = PolylineEncoder(len(MAP_LAYOUT), d, d, n, _scale(MAP_LAYOUT))
        self.risk_encoder = (
            PolylineEncoder(
                len(RISK_LAYOUT) + 1, d, d, n, _scale(RISK_LAYOUT, flag), valid_flag=True
            )
            if config.rse
            else None
        )
        self.layers = nn.ModuleList(
            EncoderLayer(
                d, config.n_heads, config.ff_factor, config.dropout, config.attention_dropout
            )
            for _ in range(config.n_encoder_layers)
        )
        tf = config.task.future_steps
        self.dense_head = mlp([d, d, tf * len(TRAJECTORY_LAYOUT)])
        self.dense_output = TrajectoryOutput()
        self.dense_future_encoder = mlp([tf * 4, d, d])
        self.dense_fusion = mlp([2 * d, d, d])
        self.register_buffer(
            "future_times",
            torch.tensor(config.task.future_times, dtype=torch.float32),
            persistent=False,
        )

    def constant_velocity_anchor(self, agents: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """The prior paths `(B, N, Tf, 7)` the dense head predicts residuals on.

        Each agent's constant-velocity path from its last observed state
        (`predictor.layers.trajectory_anchor`).
        """
        steps = torch.arange(valid.shape[-1], device=valid.device)
        last = torch.where(valid, steps, -1).max(dim=-1).values.clamp_min(0)
        index = last[..., None, None].expand(-1, -1, 1, agents.shape[-1])
        state = torch.gather(agents, 2, index)[:, :, 0] * valid.any(dim=-1, keepdim=True)
        pos = state[..., AGENT_LAYOUT.indices("x", "y")]
        vel = state[..., AGENT_LAYOUT.indices("vx", "vy")]
        t0 = state[..., AGENT_LAYOUT.index("time")]
        t = self.future_times[None, None] - t0[..., None]  # (B, N, Tf)
        position = pos[:, :, None] + vel[:, :, None] * t[..., None]
        return trajectory_anchor(position, vel[:, :, None].expand_as(position))

    def forward(self, batch: Batch) -> SceneEncoding:
        """Encode a batch: its `SCENE_FIELDS`, the only ones the model reads."""
        return self.encode(*scene_tensors(batch))

    def encode(
        self,
        agents: torch.Tensor,
        agents_valid: torch.Tensor,
        risk: torch.Tensor,
        map: torch.Tensor,
        map_valid: torch.Tensor,
    ) -> SceneEncoding:
        """Encode the scene tensors of a batch (`Batch`'s fields of the same names).

        Args:
            agents: `(B, N, Th, len(AGENT_LAYOUT))` agent histories.
            agents_valid: `(B, N, Th)` bool.
            risk: `(B, N, Th, len(RISK_LAYOUT))` risk histories (unread without RSE).
            map: `(B, M, P, len(MAP_LAYOUT))` map polylines.
            map_valid: `(B, M, P)` bool.
        """
        a_valid_steps = agents_valid
        f_a = self.agent_encoder(agents, a_valid_steps)
        f_m = self.map_encoder(map, map_valid)
        a_valid = a_valid_steps.any(dim=-1)
        m_valid = map_valid.any(dim=-1)
        a_pos = agent_positions(agents, a_valid_steps)
        m_pos = polyline_centres(map, map_valid)
        tokens = [f_a, f_m]
        positions = [a_pos, m_pos]
        valid = [a_valid, m_valid]
        if self.risk_encoder is not None:
            tokens.append(self.risk_encoder(risk, a_valid_steps))
            positions.append(a_pos)
            valid.append(a_valid)
        x = torch.cat(tokens, dim=1)
        pe = sine_embedding(torch.cat(positions, dim=1), self.config.d_encoder)
        mask = torch.cat(valid, dim=1)
        key_mask = KeyMask.of(mask, x.dtype)
        for layer in self.layers:
            x = layer(x, pe, key_mask)
        x = x * mask[..., None]
        n, m = f_a.shape[1], f_m.shape[1]
        e_a, e_m = x[:, :n], x[:, n : n + m]
        e_r = x[:, n + m :] if self.risk_encoder is not None else None

        anchor = self.constant_velocity_anchor(agents, a_valid_steps)
        dense = self.dense_output(self.dense_head, e_a, anchor)
        # Dense future fusion (MTR): the predicted future positions and velocities of every
        # agent, encoded, refine its token for the decoder.
        future_states = dense[..., _FUSED].flatten(2)
        e_a = self.dense_fusion(torch.cat([e_a, self.dense_future_encoder(future_states)], -1))
        e_a = e_a * a_valid[..., None]
        return SceneEncoding(
            agents=e_a,
            agents_pos=a_pos,
            agents_valid=a_valid,
            map=e_m,
            map_pos=m_pos,
            map_valid=m_valid,
            risk=e_r,
            dense_future=dense,
        )
