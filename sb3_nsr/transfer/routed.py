"""What DVFT and NSR-VFT share: a team learner whose env runs under :class:`wrappers.NSRRouter`, in phases."""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from sb3_nsr.common.value_decomposition import ValueDecomposition
from sb3_nsr.transfer.expert_networks import expert_router
from wrappers import NSRRouter


class RoutedTeam(ValueDecomposition):
    """
    A :class:`ValueDecomposition` learner whose training env is wrapped in :class:`wrappers.NSRRouter`, and
    whose training runs in phases, each putting the router in a mode (``phase_modes``). Subclasses say which
    phase a step count is in (``_phase``) and what happens when a phase begins (``_enter_phase``).

    A Gymnasium env (or an id) is wrapped here, with its team task's experts (:func:`expert_router`); a
    ``VecEnv`` must already hold routers, for example ``make_vec_env(env_id, n_envs, wrapper_class=expert_router)``.
    """

    phase_modes: dict[str, str]

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        if isinstance(env, VecEnv):
            if not all(env.env_is_wrapped(NSRRouter)):
                raise ValueError(
                    "The transfer algorithms need every env under wrappers.NSRRouter: build the VecEnv with "
                    "make_vec_env(env_id, n_envs, wrapper_class=sb3_nsr.transfer.expert_router), or "
                    "pass an env id or a Gymnasium env"
                )
        elif not is_wrapped(env, NSRRouter):
            env = expert_router(Monitor(env) if monitor_wrapper else env)
        return ValueDecomposition._wrap_env(env, verbose, monitor_wrapper)

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.env is not None:
            stacked = self.env.get_attr("local_observation_space", indices=[0])[0]
            self.local_observation_space = spaces.Box(stacked.low[0], stacked.high[0], dtype=stacked.dtype)
        self._current_phase: str | None = None

    def _phase(self, num_timesteps: int) -> str:
        """The phase (a key of ``phase_modes``) at ``num_timesteps``: each transfer method defines its own."""
        raise NotImplementedError

    def _enter_phase(self, phase: str) -> None:
        self.env.env_method("set_mode", self.phase_modes[phase], self._expert_probability(phase))

    def _expert_probability(self, phase: str) -> float | None:
        return None

    def _sync_phase(self) -> None:
        phase = self._phase(self.num_timesteps)
        if phase != self._current_phase:
            self._enter_phase(phase)
            self._current_phase = phase

    def _setup_learn(self, *args: Any, **kwargs: Any):
        result = super()._setup_learn(*args, **kwargs)
        self._current_phase = None
        self._sync_phase()
        return result

    def _on_step(self) -> None:
        super()._on_step()
        self._sync_phase()

    def loss_state(self) -> tuple[Any, ...]:
        return (*super().loss_state(), self._current_phase)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_current_phase"]
