"""Where an Optuna study lives (``zoo.train -optimize --storage``), and what happens to a worker's trial when the
worker dies.

``--storage`` is one of:

* a database URL that SQLAlchemy reads: ``postgresql+psycopg://user:password@host/db`` (psycopg 3, the
  ``postgresql`` extra), ``sqlite:///study.db``, ``mysql+pymysql://...``;
* the path of a journal file in an existing folder (Optuna's ``JournalFileBackend``: several processes on one
  machine, or on a shared file system, share it);
* ``memory``: nothing kept after the process.

Without ``--storage`` the study is a journal file under the log folder.

Dead workers: every running trial writes a heartbeat every ``heartbeat_interval`` seconds. A trial whose last
heartbeat is older than ``grace_period`` belongs to a worker that died (SIGKILL, a lost machine): the next worker
that starts a trial marks it failed and queues a copy of its parameters, which the next free worker runs
(Optuna's ``RetryHeartbeatStaleTrialCallback``, at most ``max_retry`` times per trial). Optuna's database
storage has heartbeats of its own, but never fails a trial that died before its first beat
(:class:`HeartbeatRDBStorage` does); its journal storage has none, so :class:`HeartbeatJournalStorage` keeps them
in the trials' system attributes, through the same hooks.
"""

from __future__ import annotations

import time
import warnings
from datetime import datetime, timedelta, timezone
from pathlib import Path

from optuna.exceptions import ExperimentalWarning, UpdateFinishedTrialError
from optuna.storages import BaseStorage, JournalStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.storages._heartbeat import BaseHeartbeat
from optuna.storages._rdb import models
from optuna.storages._rdb.storage import _create_scoped_session
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from zoo.hyperparams import UsageError

IN_MEMORY = ("memory", ":memory:")
#: File names that mean SQLite to most users; as a journal file they would be a surprise.
SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")
HEARTBEAT_ATTR = "zoo:heartbeat"


class HeartbeatJournalStorage(JournalStorage, BaseHeartbeat):
    """
    A journal file whose running trials beat: each writes the time into its system attributes every
    ``heartbeat_interval`` seconds, and a trial silent for longer than ``grace_period`` is stale. The clocks of
    the workers that share the file must agree to well within ``grace_period``.

    :param path: the journal file
    :param heartbeat_interval: seconds between two heartbeats of a running trial
    :param grace_period: seconds of silence after which a running trial is stale (default: twice the interval)
    :param heartbeat_stale_trial_callback: called with each trial failed as stale (Optuna's retry callback)
    """

    def __init__(self, path: str, heartbeat_interval: int, grace_period: int | None = None,
                 heartbeat_stale_trial_callback=None) -> None:  # fmt: skip
        super().__init__(JournalFileBackend(path))
        self.heartbeat_interval = heartbeat_interval
        self.grace_period = 2 * heartbeat_interval if grace_period is None else grace_period
        self.heartbeat_stale_trial_callback = heartbeat_stale_trial_callback

    def record_heartbeat(self, trial_id: int) -> None:
        try:
            self.set_trial_system_attr(trial_id, HEARTBEAT_ATTR, time.time())
        except UpdateFinishedTrialError:  # another worker has just failed it as stale
            pass

    def _get_stale_trial_ids(self, study_id: int) -> list[int]:
        now = time.time()
        running = self.get_all_trials(study_id, deepcopy=False, states=(TrialState.RUNNING,))
        return [trial._trial_id for trial in running if now - self._last_sign_of_life(trial) > self.grace_period]

    @staticmethod
    def _last_sign_of_life(trial) -> float:
        """The last heartbeat, or the start of a trial that died before its first one."""
        beat = trial.system_attrs.get(HEARTBEAT_ATTR)
        return float(beat) if beat is not None else trial.datetime_start.timestamp()

    def get_heartbeat_interval(self) -> int | None:
        return self.heartbeat_interval

    def get_heartbeat_stale_trial_callback(self):
        return self.heartbeat_stale_trial_callback


class HeartbeatRDBStorage(RDBStorage):
    """
    Optuna's database storage, whose stale trials also include the running ones that never beat. Optuna's own
    skips a trial without a heartbeat, and a worker starts beating only once its sampler has chosen the trial's
    parameters: a worker killed in between left its trial RUNNING for good. Such a trial is stale once its start
    is older than the grace period, on the clock of the worker that looks: the workers' clocks must agree to well
    within ``grace_period`` (Optuna stores the start in UTC, so their time zones need not).
    """

    def _get_stale_trial_ids(self, study_id: int) -> list[int]:
        stale = super()._get_stale_trial_ids(study_id)
        grace_period = 2 * self.heartbeat_interval if self.grace_period is None else self.grace_period
        started_before = datetime.now(timezone.utc).replace(tzinfo=None) - timedelta(seconds=grace_period)
        trials = models.TrialModel
        with _create_scoped_session(self.scoped_session) as session:
            never_beat = (
                session.query(trials.trial_id)
                .filter(trials.study_id == study_id, trials.state == TrialState.RUNNING, ~trials.heartbeats.any())
                .filter(trials.__table__.c.datetime_start < started_before)  # naive UTC in every database
            )
            return stale + [trial_id for (trial_id,) in never_beat]


def check_storage(storage: str | None) -> None:
    """Refuse, with a :class:`UsageError`, a ``--storage`` that is neither a URL, nor a journal file in an
    existing folder, nor ``memory``."""
    if storage is None or storage in IN_MEMORY:
        return
    if "://" in storage:
        from sqlalchemy.engine import make_url
        from sqlalchemy.exc import ArgumentError

        try:
            make_url(storage)
        except ArgumentError as exc:
            raise UsageError(f"--storage {storage!r} is not a database URL: {exc}") from None
        return
    path = Path(storage)
    if path.suffix in SQLITE_SUFFIXES:
        raise UsageError(f"--storage {storage!r}: for an SQLite database pass sqlite:///{storage}; a journal file "
                         "is any other file name")  # fmt: skip
    if path.is_dir():
        raise UsageError(f"--storage {storage!r} is a folder; pass the journal file's path")
    if not path.parent.is_dir():
        raise UsageError(f"--storage {storage!r}: the folder {str(path.parent)!r} does not exist (a journal file "
                         "goes in an existing folder; a database takes a URL such as sqlite:///study.db)")  # fmt: skip


def open_storage(storage: str | None, default_journal: Path, heartbeat_interval: int = 60,
                 grace_period: int | None = None, max_retry: int = 3) -> tuple[BaseStorage | None, str]:  # fmt: skip
    """
    The Optuna storage of ``--storage`` (checked by :func:`check_storage`) and where it lives, in words: the URL
    without its password, the journal file's path, or ``in memory``.

    :param default_journal: the journal file without ``--storage`` (its folder is created)
    :param heartbeat_interval: seconds between the heartbeats of a running trial (0: no heartbeats, and a
        killed worker's trial stays RUNNING)
    :param grace_period: seconds of silence after which a running trial is failed and retried
    :param max_retry: how many times one trial's parameters are retried
    """
    if storage in IN_MEMORY:
        return None, "in memory"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExperimentalWarning)  # heartbeats have been "experimental" since Optuna 2.9
        beats = {}
        if heartbeat_interval > 0:
            beats = {"heartbeat_interval": heartbeat_interval, "grace_period": grace_period,
                     "heartbeat_stale_trial_callback": RetryHeartbeatStaleTrialCallback(max_retry=max_retry)}  # fmt: skip
        if storage is not None and "://" in storage:
            return database(storage, beats), describe_url(storage)
        path = Path(storage) if storage is not None else default_journal
        path.parent.mkdir(parents=True, exist_ok=True)
        journal = HeartbeatJournalStorage(str(path), **beats) if beats else JournalStorage(JournalFileBackend(str(path)))
    return journal, f"journal file {path}"


def database(url: str, beats: dict, attempts: int = 5) -> RDBStorage:
    """Optuna's database storage (:class:`HeartbeatRDBStorage` when trials beat). Workers started together on an empty database all create its tables; the
    ones that lose that race (a duplicate type or table) try again, and find the tables made."""
    from sqlalchemy.exc import IntegrityError, ProgrammingError

    storage_class = HeartbeatRDBStorage if beats else RDBStorage
    for attempt in range(attempts - 1):
        try:
            return storage_class(url, **beats)
        except (IntegrityError, ProgrammingError):
            time.sleep(0.5 * (attempt + 1))
    return storage_class(url, **beats)


def describe_url(url: str) -> str:
    """The URL with its password hidden, for printing."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
