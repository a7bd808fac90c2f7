"""The multi-agent tasks of the paper's Section 4, as versioned PettingZoo ``ParallelEnv`` modules.

* :mod:`sb3_nsr.envs.gridworld_v0`: two robots cross one doorway;
* :mod:`sb3_nsr.envs.predator_prey_v0`: MPE predator-prey (mpe2's ``simple_tag`` world);
* :mod:`sb3_nsr.envs.pacman_v0`: ghosts chase Pac-Man in a maze.

Their opponents' own training tasks (one-agent Gymnasium envs) have modules of their own:
:mod:`sb3_nsr.envs.prey_escape` (the prey) and :mod:`sb3_nsr.envs.pacman_player` (Pac-Man).

Each has ``parallel_env()`` and ``env()`` (AEC), gives every agent's local view in ``infos[agent]["local_obs"]``
and the global state in ``state()``. The tasks know nothing of the wrappers or the algorithms; their Gymnasium
ids (team, source and opponent ids) are declared in :mod:`sb3_nsr.shipped_tasks`.
"""
