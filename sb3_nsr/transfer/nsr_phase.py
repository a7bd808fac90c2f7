"""The NSR phase of NSR-VFT (the paper's Algorithm 2, lines 1-9), apart from the learner that runs it."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_nsr.transfer.nsr import NSRCollector, NSRModel
from wrappers.nsr_router import nsr_distance

#: With an early end, one finished episode in this many is held out to score the fit.
HOLDOUT_EVERY = 5


class NSRPhase:
    """
    What the NSR phase gathers and decides: the finished episodes under the experts with their N-step targets
    (:class:`sb3_nsr.transfer.nsr.NSRCollector`), the fit of the NSR model on them, the early end, and ``D`` of
    the fitted model on the phase's states (which the automatic tau is read from).

    The early end (:meth:`check`): every ``check_freq`` env steps the model is fitted on four finished episodes of
    five and scored on the fifth; the phase ends once that score has not improved on its best for ``patience``
    checks. :class:`sb3_nsr.transfer.NSRValueTransfer` and ``zoo.similarity`` both drive it. It is saved with the
    learner, so that a model saved during the phase goes on from where it was.

    :param gamma: the discount of the N-step targets
    :param n_step: N
    :param target: ``"bootstrapped"`` or ``"literal"`` (:data:`sb3_nsr.transfer.nsr.TARGETS`)
    """

    def __init__(self, gamma: float, n_step: int, target: str) -> None:
        self.collector = NSRCollector(gamma, n_step, target)
        #: the env steps and the held-out loss of every check so far
        self.check_steps: list[int] = []
        self.holdout_losses: list[float] = []
        #: the env step at which :meth:`check` ended the phase (None: not ended early)
        self.end: int | None = None

    @property
    def n_episodes(self) -> int:
        return self.collector.n_episodes

    def add(self, dones: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """One VecEnv step of the phase: the ``dones`` and the router's ``infos`` of every env."""
        self.collector.add(dones, infos)

    def check(self, nsr_model: NSRModel, num_timesteps: int, patience: int, check_freq: int, seed: int | None = None,
              **fit_kwargs: Any) -> float | None:  # fmt: skip
        """
        The early end's check, at env step ``num_timesteps``: due every ``check_freq`` steps once
        ``HOLDOUT_EVERY`` episodes have finished. Fits ``nsr_model`` on the kept episodes, scores it on the held-out
        ones and sets :attr:`end` once the score has not improved for ``patience`` checks.

        :param seed: the fit's, offset by the number of checks so far
        :return: the held-out loss, or None when no check was due
        """
        last = self.check_steps[-1] if self.check_steps else 0
        if num_timesteps - last < check_freq or self.n_episodes < HOLDOUT_EVERY:  # called every env step: cheap
            return None
        held_out = range(HOLDOUT_EVERY - 1, self.n_episodes, HOLDOUT_EVERY)
        kept = [i for i in range(self.n_episodes) if i % HOLDOUT_EVERY != HOLDOUT_EVERY - 1]
        nsr_model.fit(*self.collector.samples(kept), seed=None if seed is None else seed + len(self.check_steps), **fit_kwargs)
        loss = nsr_model.loss(*self.collector.samples(held_out))
        self.check_steps.append(num_timesteps)
        self.holdout_losses.append(loss)
        if len(self.holdout_losses) - 1 - int(np.argmin(self.holdout_losses)) >= patience:
            self.end = num_timesteps
        return loss

    def fit(self, nsr_model: NSRModel, seed: int | None = None, **fit_kwargs: Any) -> tuple[np.ndarray, np.ndarray, list[float]]:
        """
        The final fit of ``nsr_model`` on every finished episode of the phase.

        :return: the phase's views ``(n, n_agents, *view)``, their targets ``(n, n_agents)`` and the loss of each epoch
        :raises RuntimeError: no episode of the phase has finished
        """
        if not self.n_episodes:
            raise RuntimeError("The NSR phase ended without a finished episode: raise nsr_steps")
        views, targets = self.collector.samples()
        return views, targets, nsr_model.fit(views, targets, seed=seed, **fit_kwargs)

    def distances(self, nsr_model: NSRModel, views: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """``D`` of the fitted ``nsr_model`` on the phase's states (:meth:`fit`'s views and targets), ``(n, n_agents)``;
        NaN where an agent had finished (its view belongs to no episode of its own)."""
        networks = nsr_model.numpy_networks()
        nsr_values = np.stack([net(views[:, i])[:, 0] for i, net in enumerate(networks)], axis=1)
        return nsr_distance(nsr_values, self.collector.expert_values(), np.isnan(targets))

    def forget_episodes(self) -> None:
        """Drop the phase's episodes once fitted (the checks and the end are kept)."""
        collector = self.collector
        self.collector = NSRCollector(collector.gamma, collector.n_step, collector.target)

    @classmethod
    def restored(cls, collector: NSRCollector) -> NSRPhase:
        """The phase of a learner saved before it was one object, from its collector (its checks and end follow as
        the learner's flat attributes, :class:`sb3_nsr.common.delegated.Delegated`)."""
        phase = cls(collector.gamma, collector.n_step, collector.target)
        phase.collector = collector
        return phase
