"""The risk-aware trajectory predictor (the paper's Fig. 2): the one place that wires it all.

`RiskAwarePredictor(config, intention_points)`: the scene encoder (`predictor.encoder`), the
intention decoder (`predictor.decoder`) and inference (softmax over the N_end x N_risk
queries, NMS to `n_modes` modes). With `rse`, `erq` and `apr` off and 64 intention points it
is the MTR baseline.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from predictor.config import ModelConfig
from predictor.decoder import IntentionDecoder, LayerPrediction
from predictor.encoder import SceneEncoder, SceneEncoding, scene_tensors
from predictor.features import TRAJECTORY_LAYOUT
from predictor.losses import LossTerms, risk_aware_loss
from predictor.prediction import Prediction, batch_nms, inference, smooth_paths
from predictor.samples import Batch

_XY = TRAJECTORY_LAYOUT.indices("mu_x", "mu_y")


@dataclass(frozen=True)
class ModelOutput:
    """A forward pass: the encoding (with the dense future) and the decoder layers' outputs.

    Every layer's from `forward` (the losses use them all); only the last one's in `predict`.
    """

    encoding: SceneEncoding
    layers: list[LayerPrediction]

    @property
    def final(self) -> LayerPrediction:
        """The last decoder layer's predictions."""
        return self.layers[-1]


class RiskAwarePredictor(nn.Module):
    """Encoder + decoder + NMS.

    Args:
        config: the model config (its `task` must match the samples).
        intention_points: `(config.n_end, 2)` endpoint intentions (m, agent frame), from
            `predictor.intentions`.
    """

    def __init__(self, config: ModelConfig, intention_points: torch.Tensor) -> None:
        super().__init__()
        self.config = config
        self.encoder = SceneEncoder(config)
        self.decoder = IntentionDecoder(config, intention_points)

    @property
    def intention_points(self) -> torch.Tensor:
        """`(N_end, 2)` the endpoint intentions."""
        return self.decoder.intention_points

    def forward(self, batch: Batch) -> ModelOutput:
        """Every stage's raw output (for the losses)."""
        encoding = self.encoder(batch)
        return ModelOutput(encoding, self.decoder(encoding))

    def loss_from(self, output: ModelOutput, batch: Batch) -> LossTerms:
        """The training loss of a forward pass (`predictor.losses.risk_aware_loss`)."""
        return risk_aware_loss(
            output.layers,
            output.encoding.dense_future,
            batch,
            self.config,
            self.decoder.intention_points,
            self.decoder.risk_levels,
        )

    def loss(self, batch: Batch) -> LossTerms:
        """Forward and loss in one call."""
        return self.loss_from(self(batch), batch)

    def final_layer(self, *scene: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The last decoder layer's predictions from the scene tensors.

        `scene` is a batch's `SCENE_FIELDS` in that order (`SceneEncoder.encode`'s arguments).
        Only that layer's heads run. Returns its trajectories `(B, Q, Tf, 7)`, logits
        `(B, Q)` and, with APR, risk `(B, Q, Tf, 3)` (`LayerPrediction`'s fields), as a
        tuple of tensors: what `torch.export` can record.
        """
        encoding = self.encoder.encode(*scene)
        final = self.decoder(encoding, every_layer=False)[-1]
        if final.risk is None:
            return final.trajectories, final.logits
        return final.trajectories, final.logits, final.risk

    def prediction_from(self, final: LayerPrediction, plain_nms: bool = False) -> Prediction:
        """The top `n_modes` modes of the last decoder layer, by decreasing probability (NMS).

        With ERQ, NMS runs within each risk level (`shared/spec/metrics.md`): the N_risk
        cells of one endpoint query end close together, and endpoint NMS across levels keeps
        one of them only. `plain_nms`: endpoint NMS over every query (the report's
        comparison).
        """
        scores = final.logits.softmax(dim=-1)
        classes = None
        if self.config.erq and not plain_nms:
            classes = torch.arange(scores.shape[1], device=scores.device) % self.config.n_risk
        keep = batch_nms(
            final.trajectories, scores, self.config.n_modes, self.config.nms_distance, classes
        )
        kept_scores = torch.gather(scores, 1, keep)
        order = kept_scores.argsort(dim=1, descending=True)
        keep = torch.gather(keep, 1, order)
        kept_scores = torch.gather(kept_scores, 1, order)
        b = keep.shape[0]
        rows = torch.arange(b, device=keep.device)[:, None]
        trajectories = smooth_paths(
            final.trajectories[rows, keep][..., _XY], self.config.path_smoothing
        )
        probabilities = kept_scores / kept_scores.sum(dim=1, keepdim=True).clamp_min(1e-12)
        mode_risk = None if final.risk is None else final.risk[rows, keep]
        risk_query = keep % self.config.n_risk if self.config.erq else None
        return Prediction(
            trajectories=trajectories,
            probabilities=probabilities,
            risk=None if mode_risk is None else mode_risk[:, 0],
            mode_risk=mode_risk,
            risk_query=risk_query,
        )

    def predict(self, batch: Batch, plain_nms: bool = False) -> Prediction:
        """Predict every target of the batch in one call (eval mode, no gradients).

        Eager PyTorch; `predictor.runtime` runs the same `final_layer` in ONNX Runtime.
        `plain_nms`: see `prediction_from`.
        """
        scene = scene_tensors(batch)
        with inference(self):
            out = self.final_layer(*scene)
            return self.prediction_from(
                LayerPrediction(out[0], out[1], out[2] if len(out) > 2 else None), plain_nms
            )


class FinalLayer(nn.Module):
    """`RiskAwarePredictor.final_layer` as a module's forward: what `torch.export` takes."""

    def __init__(self, model: RiskAwarePredictor) -> None:
        super().__init__()
        self.model = model

    def forward(self, *scene: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """`final_layer` of the scene tensors."""
        return self.model.final_layer(*scene)
