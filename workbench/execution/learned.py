"""The learned policy: the paper's DCAE + LSTM-RNN online motion generation."""

from __future__ import annotations

import numpy as np

from workbench.execution.policy import Action, Observation, Policy

DEFAULT_HORIZON_S = 12.0  # the paper's ~120 frames at 10 Hz


class LearnedPolicy(Policy):
    """The paper's online motion generation: each tick the DCAE encodes the crop, the LSTM predicts the
    next joints from the queue of past (features, joints).

    Args:
        predictor: a `learners.predictor.OnlinePredictor` (its `step(obs) -> (joints, features, confidence)`).
        horizon_s: the LSTM has no notion of "done": the episode ends after this many seconds.
    """

    name = "learned"

    def __init__(self, predictor, horizon_s: float = DEFAULT_HORIZON_S):
        super().__init__()
        self.predictor = predictor
        self.horizon_s = horizon_s
        self.last_prediction = None

    def reset(self) -> None:
        self.predictor.reset()
        self.switches = []
        self.last_prediction = None

    def predict(self, observation: Observation):
        self.last_prediction = self.predictor.step(observation.as_obs_dict())
        return self.last_prediction

    def action(self, observation: Observation, prediction) -> Action:
        """The learned policy's answer to `observation` from `prediction` (what `predict` returned for it): the
        predicted joints, a force-aware LSTM's predicted contact force, the confidence to log; the hybrid's too."""
        info = {"confidence_ratio": prediction.confidence.ratio, "signals": dict(prediction.confidence.signals)}
        return Action(np.asarray(prediction.next_joints, dtype=float), self.name,
                      done=observation.t >= self.horizon_s, info=info,
                      contact_force=getattr(prediction, "next_force", None))

    def act(self, observation: Observation) -> Action:
        return self.action(observation, self.predict(observation))
