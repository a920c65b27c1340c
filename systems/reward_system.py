"""The learned reward as a Drake system: a B-mode image in, its reward in [0, 1] out.

A thin adapter around :class:`sonographer.models.scoring.RewardScorer`; the reward is computed when the
output is evaluated and cached by Drake until the image changes.
"""

from __future__ import annotations

import os

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from sonographer.models.scoring import RewardScorer
from sonographer.planning.callback_timing import TimedCallbacks


class RewardSystem(LeafSystem):
    """Scores the current B-mode image with a trained reward network.

    .. code-block:: yaml

        name: RewardSystem
        input_ports:
        - bmode_image     # abstract np.uint8 (rows, cols), the size the model was trained on
        output_ports:
        - reward          # (1,) in [0, 1]

    Args:
        scorer: a :class:`RewardScorer`, or a checkpoint path to load one from.

    A wrong image size raises :class:`~sonographer.errors.DataError` naming both sizes.
    """

    def __init__(self, scorer: RewardScorer | str | os.PathLike):
        super().__init__()
        self._scorer = scorer if isinstance(scorer, RewardScorer) else RewardScorer.from_checkpoint(scorer)
        rows, cols = self._scorer.image_shape
        self._image = self.DeclareAbstractInputPort("bmode_image", AbstractValue.Make(np.zeros((rows, cols), np.uint8)))
        self._callbacks = TimedCallbacks("reward")
        self.DeclareVectorOutputPort("reward", 1, self._callbacks.wrap(self._calc_reward),
                                     prerequisites_of_calc={self._image.ticket()})

    def set_callback_timer(self, timer) -> None:
        """Charge the reward evaluations to ``timer`` (a ``CallbackTimer``) as "reward"; None: untimed."""
        self._callbacks.timer = timer

    @property
    def scorer(self) -> RewardScorer:
        """The scorer this system wraps (for batched scoring elsewhere)."""
        return self._scorer

    def _calc_reward(self, context, output: BasicVector) -> None:
        image = np.asarray(self._image.Eval(context))
        output.SetAtIndex(0, float(self._scorer.score(image[None])[0]))
