"""Optuna samplers: ``trial -> hyperparameters`` in yaml form (``policy_kwargs`` as a mapping, merged into the
entry's own ``policy_kwargs`` by the objective), so the best trial prints as a ready-to-paste yaml entry."""

from __future__ import annotations

from typing import Any

import optuna

NET_ARCHS = {"tiny": [64], "small": [64, 64], "medium": [128, 128], "big": [256, 256]}


def sample_dqn_params(trial: optuna.Trial) -> dict[str, Any]:
    """DQN's search space (the zoo's, trimmed): the same for the team learners, which are DQN-like."""
    net_arch = trial.suggest_categorical("net_arch", list(NET_ARCHS))
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.98, 0.99, 0.995]),
        "buffer_size": trial.suggest_categorical("buffer_size", [10_000, 50_000, 100_000, 1_000_000]),
        "batch_size": trial.suggest_categorical("batch_size", [16, 32, 64, 128, 256]),
        "target_update_interval": trial.suggest_categorical("target_update_interval", [100, 500, 1000, 5000]),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.5),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.0, 0.2),
        "train_freq": trial.suggest_categorical("train_freq", [1, 4, 8, 16]),
        "policy_kwargs": {"net_arch": NET_ARCHS[net_arch]},
    }


def sample_vdn_params(trial: optuna.Trial) -> dict[str, Any]:
    return sample_dqn_params(trial)


def sample_qmix_params(trial: optuna.Trial) -> dict[str, Any]:
    """VDN's space plus the mixer's width (``policy_kwargs.mixer_kwargs.embed_dim``)."""
    params = sample_dqn_params(trial)
    params["policy_kwargs"]["mixer_kwargs"] = {"embed_dim": trial.suggest_categorical("embed_dim", [16, 32, 64])}
    return params


# ------------------------------------------------------------------------------------ the transfer methods
# Their phase budgets (nsr_steps, pretrain_steps) and delta / pretrain_epsilon stay as the yaml entry has them.
def _nsr_space(trial: optuna.Trial, params: dict[str, Any]) -> dict[str, Any]:
    """NSR-VFT's own: the similarity threshold ``nsr_tau`` (the paper's tau; ``tau`` is SB3's soft-update
    coefficient) and the window ``n_step`` of the N-step returns. A sampled tau is fixed: an entry's routed
    fraction and outlier fence, which choose an automatic tau, are then not used."""
    params["nsr_tau"] = trial.suggest_float("nsr_tau", 0.1, 10.0, log=True)
    params["n_step"] = trial.suggest_categorical("n_step", [1, 2, 3, 5, 10])
    return params


def _dvft_space(trial: optuna.Trial, params: dict[str, Any]) -> dict[str, Any]:
    """DVFT's own: ``alpha``, the weight of the distillation term during pre-training."""
    params["alpha"] = trial.suggest_float("alpha", 0.0, 1.0)
    return params


def sample_nsr_vdn_params(trial: optuna.Trial) -> dict[str, Any]:
    """VDN's space plus ``nsr_tau`` and ``n_step``."""
    return _nsr_space(trial, sample_vdn_params(trial))


def sample_nsr_qmix_params(trial: optuna.Trial) -> dict[str, Any]:
    """QMIX's space plus ``nsr_tau`` and ``n_step``."""
    return _nsr_space(trial, sample_qmix_params(trial))


def sample_dvft_vdn_params(trial: optuna.Trial) -> dict[str, Any]:
    """VDN's space plus ``alpha``."""
    return _dvft_space(trial, sample_vdn_params(trial))


def sample_dvft_qmix_params(trial: optuna.Trial) -> dict[str, Any]:
    """QMIX's space plus ``alpha``."""
    return _dvft_space(trial, sample_qmix_params(trial))


def merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated with ``update``, nested mappings merged (``policy_kwargs.mixer_kwargs``)."""
    out = dict(base)
    for key, value in update.items():
        out[key] = merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out
