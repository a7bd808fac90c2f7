"""K runs of one team learner trained in one process, in lockstep, their updates done as one."""

from __future__ import annotations

import math
import os
import types
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cloudpickle
import numpy as np
import torch as th
from stable_baselines3.common.buffers import BaseBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_nsr.common.flat_parameters import FlatParameters
from sb3_nsr.common.seed_layers import bind_seed_weights, seed_batched_copy
from sb3_nsr.common.value_decomposition import ValueDecomposition


class SeedBatch:
    """
    K runs of one learner, each an ordinary learner with its own seed, envs, replay buffer, RNG streams, logger and
    callbacks, trained in lockstep: every run collects its steps as ``learn`` would, then the runs that are due
    for an update make it together. An update pays about 2.5 ms of fixed cost (``BENCHMARKS.md``, "Speed") whatever
    its size; a seed batch pays it once for K runs.

    The K runs' weights are the rows of one tensor, (K, n_weights): each learner's own parameters are views of its
    row (:meth:`FlatParameters.move_into`), so a learner acts, evaluates and saves as it always does, and each run's
    zip loads as an ordinary single model. An update evaluates the learner's own loss (:meth:`ValueDecomposition.
    seed_batched`) on networks with a leading seed dimension (:mod:`sb3_nsr.common.seed_layers`), on the K
    minibatches concatenated, one loss per run; one backward pass; each run's gradient clipped to its own
    ``max_grad_norm``; and one step of one optimizer over the K rows. Adam works element by element, with a step
    count per row, so that step is each run's own Adam step; a learner's optimizer shares its state with the batch's,
    and saves it.

    A run samples only from its own buffer, with its own generator, and its loss depends only on its own rows: its
    learning does not depend on which runs share its batch. A run that is not due for an update (still before its
    ``learning_starts`` or in its NSR phase, or stopped by its callback) gets none: its rows of the batch are filled
    with another run's minibatch and its loss is left out. When fewer than half the runs are due
    (:attr:`fewest_batched`), those update one by one, each through its own ``train``.

    Example::

        from sb3_nsr import QMIX, SeedBatch

        runs = SeedBatch([QMIX("MlpPolicy", make_vec_env("GridWorldMap1-v0", 4, seed=s), seed=s) for s in range(5)])
        runs.learn(200_000, callback=[EvalCallback(...) for s in range(5)])
        runs.learners[3].save("qmix_seed_3")  # loads with QMIX.load, as any QMIX

    The transfer learners batch too: each run's NSR phase (its early end, its automatic tau, its distillation) and
    DVFT's pre-training are its own, and its updates join the batch's once it is due.

    A batch saved mid-run (``learn``'s ``save_path``, :meth:`save`) and loaded (:meth:`load`) goes on exactly where
    it stopped::

        runs.learn(200_000, save_path="batch.pt", save_freq=10_000)  # killed after 130,000 steps
        runs = SeedBatch.load("batch.pt")  # the batch at 130,000 steps, its callbacks with it
        runs.learn(200_000 - runs.num_timesteps, callback=runs.callbacks, reset_num_timesteps=False)

    :param learners: the runs, of one class and the same settings that the update reads
        (:meth:`ValueDecomposition.update_signature`): any of the six learners
    """

    def __init__(self, learners: Sequence[ValueDecomposition]) -> None:
        self.learners = list(learners)
        check_lockstep(self.learners)
        #: The callbacks saved with the batch (:meth:`load`), one per run; None for a new batch
        self.callbacks: list[MaybeCallback] | None = None
        n_seeds = len(self.learners)
        first = self.learners[0]
        device = first.device
        # One row per run; the learners' parameters become views of their rows, online and target alike.
        self.online_weights = th.zeros(n_seeds, first.policy.flat_parameters.flat.numel(), device=device)
        self.target_weights = th.zeros_like(self.online_weights)
        for k, learner in enumerate(self.learners):
            learner.policy.flat_parameters.move_into(self.online_weights[k], learner.policy.optimizer)
            FlatParameters(learner.q_net_target).move_into(self.target_weights[k])
            learner.q_net.agents.reset_numpy_heads()  # acting reads the weights in place: in their new place
        # The seed-batched networks read views of the rows, so that every step of the optimizer shows at once; the
        # online ones are leaves of autograd.
        self.q_net = seed_batched_copy(first.q_net, n_seeds)
        self.q_net_target = seed_batched_copy(first.q_net_target, n_seeds)
        self._online_leaves = bind_seed_weights(self.q_net, first.q_net, self.online_weights, requires_grad=True)
        bind_seed_weights(self.q_net_target, first.q_net_target, self.target_weights)
        self._rows = [learner.policy.flat_parameters.flat for learner in self.learners]
        self.optimizer = first.policy.optimizer_class(self._rows, lr=first.policy.optimizer.param_groups[0]["lr"],
                                                      **first.policy.optimizer_kwargs)  # fmt: skip
        for row, learner in zip(self._rows, self.learners):
            self.optimizer.state[row] = learner.policy.optimizer.state[row]  # one state, in both optimizers

    def save(self, path: str | os.PathLike, callbacks: Sequence[MaybeCallback] | None = None) -> None:
        """
        The whole batch as it stands, to go on from exactly there (:meth:`load`): every run with its envs in the
        middle of their episodes, its replay buffer, its numpy and torch streams, its transfer phase and its
        optimizer's state. A run's zip (``learners[k].save``) holds what SB3 saves, weights, optimizer and settings:
        a run loaded from it starts new episodes, and its streams start again from its seed. Loggers are left out,
        since their files are the caller's; the runs' Monitor files are cut back on load to the episodes they held
        at the save, and appended to.

        :param path: the file (``torch.save``'s format)
        :param callbacks: one per run, saved with the runs (their counters, an ``EvalCallback``'s evaluations and
            eval envs), to go on with them: :attr:`callbacks` of the loaded batch
        """
        # One pickle of the K runs: tensors that share storage (a run's parameters are views of its row) and objects
        # that several parts hold (the stream that the buffer and the exploration share, a callback's model) stay
        # shared. Written next to its place and then moved there, so that a process killed while writing leaves the
        # last file whole.
        part = f"{os.fspath(path)}.part"
        th.save({"learners": self.learners, "callbacks": None if callbacks is None else list(callbacks)}, part,
                pickle_module=RUN_PICKLING)  # fmt: skip
        os.replace(part, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> SeedBatch:
        """
        The batch that :meth:`save` wrote, to go on with ``learn(remaining_steps, callback=batch.callbacks,
        reset_num_timesteps=False)``: it learns as the batch that was saved would have learnt on. Each run and
        callback logs as ``learn`` sets it up (SB3's default logger) unless the run is given one again
        (``learners[k].set_logger``).

        :param path: a file of :meth:`save`
        """
        saved = th.load(path, weights_only=False)
        for learner in saved["learners"]:
            learner._custom_logger = False
        batch = cls(saved["learners"])
        batch.callbacks = saved["callbacks"]
        return batch

    @property
    def n_seeds(self) -> int:
        return len(self.learners)

    @property
    def num_timesteps(self) -> int:
        """The most steps any run has taken (the runs step in lockstep: they differ only once one has stopped)."""
        return max(learner.num_timesteps for learner in self.learners)

    @property
    def fewest_batched(self) -> int:
        """The fewest runs due at once that update together; fewer update one by one. An update of the K rows costs
        what 2 to 3.3 updates of one run cost at K = 5 (``BENCHMARKS.md``, "Five seeds in one process"), whatever
        the number of runs due, so below half of K the runs' own updates cost less."""
        return max(2, math.ceil(self.n_seeds / 2))

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback | Sequence[MaybeCallback] = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
        save_path: str | os.PathLike | None = None,
        save_freq: int = 0,
    ) -> SeedBatch:
        """
        SB3's ``learn`` for each run (``OffPolicyAlgorithm.learn``: its ``_setup_learn``, ``collect_rollouts`` and
        callbacks), the K runs in turn at every step, their updates made together (:meth:`train`).

        :param callback: one callback per run (a list of K), or none
        :param progress_bar: a progress bar of the first run (the others keep its pace)
        :param save_path: where to write the batch as it stands (:meth:`save`) every ``save_freq`` steps of a run,
            each time in place of the last: a batch killed mid-run goes on from there (:meth:`load`), as if it had
            not stopped, since the file is written between two iterations of the loop below
        :param save_freq: steps of a run between two saves (0: none)
        """
        callbacks = list(callback) if isinstance(callback, Sequence) else [callback] * self.n_seeds
        if len(callbacks) != self.n_seeds:
            raise ValueError(f"Give one callback per run: {self.n_seeds} runs, {len(callbacks)} callbacks")
        given = list(callbacks)  # what save writes: SB3's wrappers (the progress bar) are the learn call's own
        totals = []
        for k, learner in enumerate(self.learners):
            total, callbacks[k] = learner._setup_learn(total_timesteps, callbacks[k], reset_num_timesteps,
                                                       tb_log_name or type(learner).__name__, progress_bar and k == 0)  # fmt: skip
            callbacks[k].on_training_start(locals(), globals())
            totals.append(total)
        running = [learner.num_timesteps < total for learner, total in zip(self.learners, totals)]
        saved_at = self.num_timesteps
        while any(running):
            due: dict[int, int] = {}
            for k, learner in enumerate(self.learners):
                if not running[k]:
                    continue
                rollout = learner.collect_rollouts(learner.env, train_freq=learner.train_freq, action_noise=learner.action_noise,
                                                   callback=callbacks[k], learning_starts=learner.learning_starts,
                                                   replay_buffer=learner.replay_buffer, log_interval=log_interval)  # fmt: skip
                if not rollout.continue_training:
                    running[k] = False
                    continue
                if learner.num_timesteps > 0 and learner.num_timesteps > learner.learning_starts:
                    gradient_steps = learner.gradient_steps if learner.gradient_steps >= 0 else rollout.episode_timesteps
                    if gradient_steps > 0:
                        due[k] = gradient_steps
                running[k] = learner.num_timesteps < totals[k]
            if due:
                self.train(due)
            if save_path is not None and save_freq > 0 and self.num_timesteps // save_freq > saved_at // save_freq:
                self.save(save_path, given)
                saved_at = self.num_timesteps
        for callback_k in callbacks:
            callback_k.on_training_end()
        return self

    def train(self, gradient_steps: dict[int, int]) -> None:
        """
        The updates that the runs ``gradient_steps`` names are due for (run index -> number of gradient steps, as
        ``ValueDecomposition.train`` would make them), made together, with each run's own logging.
        """
        due = [k for k in sorted(gradient_steps) if self.learners[k].ready_to_update()]
        if len(due) < self.fewest_batched:
            for k in due:  # each run's own update, through its own optimizer (whose state the batch's shares)
                self.learners[k].train(gradient_steps[k], self.learners[k].batch_size)
            return
        steps = {gradient_steps[k] for k in due}
        if len(steps) != 1:
            raise ValueError(f"The runs of a seed batch update in lockstep; due for different numbers of gradient steps: {gradient_steps}")
        n_steps = steps.pop()
        if len({self.learners[k].loss_state() for k in due}) != 1:
            raise ValueError("The runs updated together must be in the same phase of their loss, got "
                             f"{ {k: self.learners[k].loss_state() for k in due} }")  # fmt: skip
        for k in due:
            learner = self.learners[k]
            learner.policy.set_training_mode(True)
            learner._update_learning_rate(learner.policy.optimizer)
        learning_rates = {self.learners[k].policy.optimizer.param_groups[0]["lr"] for k in due}
        if len(learning_rates) != 1:
            raise ValueError(f"The runs of a seed batch share one learning rate at each update, got {sorted(learning_rates)}")
        self.optimizer.param_groups[0]["lr"] = learning_rates.pop()
        first = self.learners[0]
        learns = th.zeros(self.n_seeds, device=first.device)
        learns[due] = 1.0
        losses = []
        for _ in range(n_steps):
            samples = {k: self.learners[k].replay_buffer.sample(first.batch_size, env=self.learners[k]._vec_normalize_env) for k in due}
            minibatch = concatenate([samples.get(k, samples[due[0]]) for k in range(self.n_seeds)])
            # The loss of a run that is due; the batch's other rows carry a due run's minibatch, their loss left out.
            proxy = self.learners[due[0]]
            loggers = [learner.logger if k in due else None for k, learner in enumerate(self.learners)]
            with proxy.seed_batched(self.q_net, self.q_net_target, loggers):
                run_losses = proxy.compute_loss(minibatch)
            run_losses = run_losses.reshape(-1) if self.n_seeds == 1 else run_losses  # one run: the learner's own number
            if run_losses.shape != (self.n_seeds,):
                raise ValueError(f"{type(proxy).__name__}.compute_loss gave a loss of shape {tuple(run_losses.shape)} in a "
                                 f"seed batch of {self.n_seeds}: one per run is needed (ValueDecomposition.regression_loss)")  # fmt: skip
            losses.append(run_losses.detach())
            self.gradient_step((run_losses * learns).sum(), due)
        losses_by_run = th.stack(losses).mean(dim=0).tolist()
        for k in due:
            learner = self.learners[k]
            learner._n_updates += n_steps
            learner.logger.record("train/n_updates", learner._n_updates, exclude="tensorboard")
            learner.logger.record("train/loss", losses_by_run[k])

    def gradient_step(self, loss: th.Tensor, due: list[int]) -> None:
        """One optimizer step of the runs ``due`` on ``loss`` (the sum of their losses), each run's gradient clipped
        to its own ``max_grad_norm`` as ``ValueDecomposition.gradient_step`` clips one run's."""
        for leaf in self._online_leaves:
            leaf.grad = None
        loss.backward()
        # The runs' gradients as rows, (K, n_weights), laid out as their weights are.
        gradients = th.cat([leaf.grad.reshape(self.n_seeds, -1) if leaf.grad is not None else leaf.new_zeros(self.n_seeds, leaf[0].numel())
                            for leaf in self._online_leaves], dim=1)  # fmt: skip
        max_norms = th.tensor([learner.max_grad_norm for learner in self.learners], device=gradients.device)
        norms = th.linalg.vector_norm(gradients, dim=1)
        gradients.mul_((max_norms / (norms + 1e-6)).clamp(max=1.0).unsqueeze(1))
        for k, row in enumerate(self._rows):
            row.grad = gradients[k] if k in due else None
        self.optimizer.step()


class RunPickler(cloudpickle.Pickler):
    """
    cloudpickle (a run holds closures: its schedules, its envs' makers), with three exceptions:

    - a replay buffer is saved with the rows it has filled: SB3 allocates its arrays whole at the start (Pac-Man's
      buffer of 250,000 transitions takes 7.5 GB), and they are allocated so again on load;
    - SB3 loggers are left out: their files are the caller's;
    - a Monitor's open csv file is saved as its name and length: on load it is cut back to the episodes it held
      then, and appended to.
    """

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, BaseBuffer):
            n_filled = obj.buffer_size if obj.full else obj.pos
            return refilled_buffer, (type(obj), {key: filled_rows(value, obj.buffer_size, n_filled) for key, value in vars(obj).items()})
        if isinstance(obj, Logger):
            return no_logger, ()
        if isinstance(obj, ResultsWriter):
            obj.file_handler.flush()
            return reopened_monitor_file, (obj.file_handler.name, obj.file_handler.tell(), tuple(obj.logger.fieldnames[3:]))
        return super().reducer_override(obj)


#: ``torch.save``'s ``pickle_module`` for :meth:`SeedBatch.save`.
RUN_PICKLING = types.SimpleNamespace(Pickler=RunPickler, __name__="sb3_nsr.common.seed_batch.RUN_PICKLING")


@dataclass(frozen=True)
class FilledRows:
    """The first rows of a buffer's array, and the shape the whole array has. The rows are a tensor on the array's
    memory, so that ``torch.save`` writes them straight to the file (a numpy array is first pickled in memory)."""

    rows: th.Tensor
    shape: tuple[int, ...]

    def refilled(self) -> np.ndarray:
        rows = self.rows.numpy()
        array = np.zeros(self.shape, dtype=rows.dtype)
        array[: len(rows)] = rows
        return array


def filled_rows(value: Any, buffer_size: int, n_filled: int) -> Any:
    """A buffer's attribute with its arrays of ``buffer_size`` rows (alone or in a dict, as a dict buffer's
    observations are) cut to their first ``n_filled``."""
    if isinstance(value, dict):
        return {key: filled_rows(item, buffer_size, n_filled) for key, item in value.items()}
    if isinstance(value, np.ndarray) and value.ndim > 0 and value.shape[0] == buffer_size:
        return FilledRows(th.from_numpy(np.ascontiguousarray(value[:n_filled])), value.shape)
    return value


def refilled_buffer(buffer_class: type, state: dict[str, Any]) -> BaseBuffer:
    def refilled(value: Any) -> Any:
        if isinstance(value, dict):
            return {key: refilled(item) for key, item in value.items()}
        return value.refilled() if isinstance(value, FilledRows) else value

    buffer = buffer_class.__new__(buffer_class)
    buffer.__dict__.update({key: refilled(value) for key, value in state.items()})
    return buffer


def no_logger() -> None:
    return None


def reopened_monitor_file(filename: str, length: int, extra_keys: tuple[str, ...]) -> ResultsWriter:
    # The episodes that a killed run wrote after its last save are played again after the load.
    os.truncate(filename, length)
    return ResultsWriter(filename, extra_keys=extra_keys, override_existing=False)


def concatenate(samples: Sequence[Any]) -> Any:
    """K minibatches (SB3's sample tuples, of tensors or dicts of tensors) as one, seed-major along the batch axis."""
    fields = []
    for values in zip(*samples):
        if isinstance(values[0], dict):
            fields.append({key: th.cat([value[key] for value in values]) for key in values[0]})
        elif values[0] is None:
            fields.append(None)
        else:
            fields.append(th.cat(values))
    return type(samples[0])(*fields)


def batchable(model_class: type) -> bool:
    """Whether runs of ``model_class`` can train as a seed batch: ValueDecomposition's learners whose update is its
    own (``train``), with a loss per run under :meth:`ValueDecomposition.seed_batched` (all six of this library)."""
    return isinstance(model_class, type) and issubclass(model_class, ValueDecomposition) and model_class.train is ValueDecomposition.train


def check_lockstep(learners: Sequence[ValueDecomposition]) -> None:
    """Raise a ``ValueError`` that says what differs unless the learners can update as one."""
    if not learners:
        raise ValueError("A seed batch needs at least one learner")
    if len({id(learner) for learner in learners}) != len(learners):
        raise ValueError("A learner appears twice in the seed batch")
    for learner in learners:
        if not batchable(type(learner)):
            raise ValueError(f"A seed batch trains learners whose update is ValueDecomposition's own, not {type(learner).__name__}")
        if learner.replay_buffer is None:
            raise ValueError("A seed batch's learners must be set up (built with _init_setup_model=True)")
    first = learners[0].update_signature()
    for k, learner in enumerate(learners[1:], start=1):
        differs = [key for key, value in learner.update_signature().items() if value != first[key]]
        if differs:
            raise ValueError(f"The runs of a seed batch must share what the update reads; run {k} differs from run 0 in {differs}")
