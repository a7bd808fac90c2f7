"""Where the team task differs from the robots' source tasks: the NSR distance ``D`` per cell (Figures 5 / 6).

    python -m zoo.similarity --env GridWorldMap1-v0 --n-step 2 --out docs/figures        # the pictures in docs/figures
    python -m zoo.similarity --env GridWorldMap2-v0 --n-step 2 --out docs/figures
    python -m zoo.similarity --env GridWorldMap2-v0 --target literal --n-step 3 --tau 1.0
    python -m zoo.similarity --trained-agent logs/nsr_qmix/GridWorldMap1-v0_1/GridWorldMap1-v0.zip
    python -m zoo.similarity --env PredatorPrey-v0 --nsr-steps 20000 --gamma 0.95

1. **NSR phase.** Without ``--trained-agent`` the NSR model is fitted exactly as ``NSRVDN`` / ``NSRQMIX`` fit
   it in their NSR phase (Algorithm 2, lines 1-12): ``--nsr-steps`` env steps of a one-env ``DummyVecEnv``
   whose :class:`wrappers.NSRRouter` runs in ``"experts"`` mode (each robot follows its shipped expert with
   probability ``--delta``, else a random action; seeded with ``--seed``), the episodes turned into N-step
   targets by :class:`sb3_nsr.transfer.nsr.NSRCollector`, then :meth:`NSRModel.fit` with its defaults and
   ``seed=--seed`` (the networks are initialised after ``torch.manual_seed(--seed)``). Its episodes start on
   random cells (``reset(options={"random_starts": True})``, the grid yaml's ``nsr_reset_options``): from the
   fixed starts the experts deadlock at the doorway and robot 1 never sees the far room. Visits per cell are
   counted from the start views of that phase (a robot's position is channel 1 of its local view). With
   ``--trained-agent`` the zip's NSR model is used and there are no visits (``-1``).
2. **D per cell** (Figure 5a). A robot's local view depends on its own position only: for every floor cell the
   view is taken from ``reset(options={"positions": ...})`` (the other robot on another free cell), and
   ``D = |R(view) - max_a q(view, a)|`` with the robot's NSR network and expert, on every cell but the robot's
   own goal (its episode ends there). Written: ``similarity_<env>.png`` (one heatmap per robot) and
   ``similarity_<env>.csv`` (``agent,row,col,visits,D``).
3. **One greedy episode** (Figures 5b / 6b), ``trajectory_<env>.png``. With ``--trained-agent``: the model's
   team under its router (``configure_router``, the model's ``tau`` unless ``--tau`` is given), solid where a
   robot's step was routed to its expert, dashed where the team's learned action was executed. Without one the
   team's action is the experts' own greedy action, so routing changes nothing: the experts' greedy path is
   drawn under the router in route mode with ``--tau``, solid where ``max_i D_i <= tau`` (the joint rule would
   route) and dashed where it would hand control to the team.
4. Printed: the files written (with ``--print-episode`` also the episode step by step), per robot the 4 cells of largest ``D`` with their BFS distance to the (nearest)
   doorway, and its median ``D`` within two steps of the doorway and elsewhere.

A task that is not a grid world and declares a ``view_measure`` (:class:`sb3_nsr.ViewMeasure`;
``PredatorPrey-v0``: each adversary's distance to the prey): the same NSR phase (experts with probability
``--delta``), then ``D`` of every visited agent view against that measure of the view, binned; written as
``similarity_<env>.csv`` (``target,n_step,bin,samples,D_mean``) and printed.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_nsr.transfer.nsr_phase import NSRPhase
from zoo.runs import EnvMethods, play_episode
from zoo.similarity_figures import plot_similarity, plot_trajectory
from zoo.user_tasks import add_task_arguments, import_task_modules

DEFAULT_ENV = "GridWorldMap1-v0"
CSV_COLUMNS = ("agent", "row", "col", "visits", "D")
TOP_K = 4


@dataclass
class Row:
    """One robot on one floor cell."""

    agent: str
    row: int
    col: int
    visits: int
    D: float
    doorway_distance: int


def get_parser() -> argparse.ArgumentParser:
    """:return: the parser of ``python -m zoo.similarity``."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add = parser.add_argument
    add("--env", default=DEFAULT_ENV, help="team id: a grid world (a --layout of yours too), or a task with a view_measure (PredatorPrey-v0)")
    add("--expert-dir", default=None, help="folder of the experts (default: the shipped sb3_nsr/pretrained)")
    add("--nsr-steps", type=int, default=20_000, help="env steps of the NSR phase")
    add("--n-step", type=int, default=1, help="N of the N-step returns")
    add("--delta", type=float, default=0.8, help="probability of following the expert in the NSR phase")
    add("--target", default="bootstrapped", choices=("bootstrapped", "literal"), help="NSR target")
    add("--gamma", type=float, default=0.9, help="discount factor")
    add("--seed", type=int, default=0, help="seed of the NSR phase and of the fit")
    add("--tau", type=float, default=None, help="similarity threshold of the episode figure (default: the model's, else 1.0)")
    add("--out", default="docs/figures", help="folder of the figures and the CSV")
    add("--trained-agent", default=None, help="zip of an NSRVDN / NSRQMIX model: its NSR model and team")
    add("--print-episode", action="store_true", help="also print the episode step by step: cells, D, who acted")
    add_task_arguments(parser)
    return parser


# ------------------------------------------------------------------------------------------------ envs
def make_router_vec_env(env_id: str, seed: int | None = None):
    """A one-env ``DummyVecEnv`` of the team id under :class:`wrappers.NSRRouter` with its task's experts."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_nsr.transfer import expert_router

    return make_vec_env(env_id, n_envs=1, seed=seed, wrapper_class=expert_router)


def _router(vec_env):
    from stable_baselines3.common.env_util import unwrap_wrapper

    from wrappers import NSRRouter

    return unwrap_wrapper(vec_env.envs[0], NSRRouter)


def draws_cells(env_id: str) -> bool:
    """Whether ``env_id`` is a grid world, whose D this tool draws per cell (any layout: a user's too)."""
    import gymnasium as gym

    from sb3_nsr.envs.gridworld_v0 import GridWorldEnv

    env = gym.make(env_id)
    try:
        return isinstance(env.unwrapped.parallel_env, GridWorldEnv)
    finally:
        env.close()


def grid_of(vec_env):
    """The grid world (``GridWorldEnv``) behind the team env."""
    return vec_env.envs[0].unwrapped.parallel_env


def positions_of(local_obs: np.ndarray) -> list[tuple[int, int]]:
    """Each robot's cell, from its local view (channel 1)."""
    return [tuple(int(x) for x in np.argwhere(view[1] > 0)[0]) for view in local_obs]


# ------------------------------------------------------------------------------------------------ NSR phase
def fit_nsr_model(env_id: str, nsr_steps: int, n_step: int = 1, delta: float = 0.8, target: str = "bootstrapped",
                  gamma: float = 0.9, seed: int = 0, random_starts: bool = True) -> tuple[Any, np.ndarray]:  # fmt: skip
    """
    The NSR phase of ``NSRVDN`` / ``NSRQMIX`` (:class:`sb3_nsr.transfer.nsr_phase.NSRPhase`), driven directly:
    experts mode with ``delta``, then the fit. With ``random_starts`` the episodes start anywhere, as with the
    grid worlds' ``nsr_reset_options``.

    :return: the fitted :class:`sb3_nsr.transfer.nsr.NSRModel` and the visits ``(n_agents, H, W)`` of the
        robots' start views
    """
    vec_env = make_router_vec_env(env_id, seed)
    grid = grid_of(vec_env)
    visits = np.zeros((_router(vec_env).n_agents, *grid.layout.shape), dtype=np.int64)

    def count_visits(infos: list[dict[str, Any]]) -> None:
        for i, view in enumerate(infos[0]["start_local_obs"]):
            visits[i] += view[1] > 0  # a robot already on its goal shows an empty view

    model, _ = run_nsr_phase(vec_env, nsr_steps, n_step, delta, target, gamma, seed, {"random_starts": random_starts}, count_visits)
    return model, visits


def run_nsr_phase(vec_env, nsr_steps: int, n_step: int, delta: float, target: str, gamma: float, seed: int,
                  reset_options: dict[str, Any] | None = None, on_step: Any = None) -> tuple[Any, NSRPhase]:  # fmt: skip
    """
    ``nsr_steps`` steps of a one-env router VecEnv in experts mode (``delta``), gathered by an :class:`NSRPhase`,
    then the NSR model fitted on them; ``on_step(infos)`` sees every step. Closes ``vec_env``.

    :return: the fitted model and the phase (its episodes still there)
    """
    import torch as th

    from sb3_nsr.transfer.nsr import NSRModel

    router = _router(vec_env)
    router.set_mode("experts", delta)
    router.configure(report_start_views=True, **({} if reset_options is None else {"reset_options": reset_options}))
    phase = NSRPhase(gamma, n_step, target)
    vec_env.reset()
    dummy_action = np.zeros((1, router.n_agents), dtype=np.int64)  # ignored: every agent's action comes from the router
    for _ in range(nsr_steps):
        _, _, dones, infos = vec_env.step(dummy_action)
        if on_step is not None:
            on_step(infos)
        phase.add(dones, infos)
    vec_env.close()
    if not phase.n_episodes:
        raise ValueError(f"the NSR phase ended without a finished episode: raise --nsr-steps ({nsr_steps})")
    th.manual_seed(seed)
    model = NSRModel(_one_view_space(router), router.n_agents)
    phase.fit(model, seed=seed)
    return model, phase


def _one_view_space(router):
    from gymnasium import spaces

    stacked = router.unwrapped.local_observation_space
    return spaces.Box(stacked.low[0], stacked.high[0], dtype=stacked.dtype)


def load_trained_agent(path: str | Path):
    """An ``NSRQMIX`` or ``NSRVDN`` zip (whichever loads)."""
    from sb3_nsr import NSRQMIX, NSRVDN

    errors = []
    for cls in (NSRQMIX, NSRVDN):
        try:
            return cls.load(path, device="cpu")
        except Exception as exc:  # noqa: BLE001  the other class's policy does not match the zip
            errors.append(f"{cls.__name__}: {type(exc).__name__}: {exc}")
    raise ValueError(f"cannot load {str(path)!r} as NSRQMIX or NSRVDN ({'; '.join(errors)})")


# ------------------------------------------------------------------------------------------------ D per cell
def cell_views(env_id: str) -> dict[str, dict[tuple[int, int], np.ndarray]]:
    """Every robot's local view on every floor cell but its goal: ``views[robot][(row, col)]``, shape ``(3, H, W)``."""
    vec_env = make_router_vec_env(env_id)
    grid = grid_of(vec_env)
    team = vec_env.envs[0]
    layout = grid.layout
    floor = [tuple(int(x) for x in c) for c in np.argwhere(~layout.walls)]
    views: dict[str, dict[tuple[int, int], np.ndarray]] = {}
    for i, robot in enumerate(grid.possible_agents):
        (other,) = [r for r in grid.possible_agents if r != robot]
        views[robot] = {}
        # Not the robot's own goal: its episode ends there, so D is not defined on it.
        for cell in (c for c in floor if c != layout.goals[robot]):
            free = [c for c in (layout.starts[other], *floor) if c != cell and c != layout.goals[other]]
            _, info = team.reset(options={"positions": {robot: cell, other: free[0]}})
            views[robot][cell] = info["local_obs"][i].copy()
    vec_env.close()
    return views


def distance_table(env_id: str, nsr_networks, visits: np.ndarray | None = None) -> list[Row]:
    """``D`` of every robot on every floor cell, with the NSR-phase visits and the distance to the doorway."""
    import gymnasium as gym

    from sb3_nsr.envs.gridworld_v0 import bfs_distances
    from sb3_nsr.transfer.expert_networks import expert_networks
    from wrappers.nsr_router import nsr_distance

    layout = gym.make(env_id).unwrapped.parallel_env.layout
    doorway = np.min([np.where(d < 0, np.iinfo(np.int64).max, d) for d in (bfs_distances(layout.walls, c) for c in layout.doorways)], axis=0)
    experts = expert_networks(env_id)
    rows = []
    for i, (robot, by_cell) in enumerate(cell_views(env_id).items()):
        cells = list(by_cell)
        batch = np.stack([by_cell[c] for c in cells])
        distances = nsr_distance(nsr_networks[i](batch)[:, 0], experts[i](batch).max(axis=-1))
        for cell, d in zip(cells, distances):
            count = -1 if visits is None else int(visits[i][cell])
            rows.append(Row(robot, cell[0], cell[1], count, float(d), int(doorway[cell])))
    return rows


def similarity_table(env_id: str = DEFAULT_ENV, nsr_steps: int = 20_000, n_step: int = 1, delta: float = 0.8,
                     target: str = "bootstrapped", gamma: float = 0.9, seed: int = 0,
                     return_networks: bool = False):  # fmt: skip
    """
    Fit the NSR model under the shipped experts and return ``D`` per robot per floor cell (:class:`Row`).

    :param return_networks: also return the fitted NSR networks (numpy, one per robot)
    """
    model, visits = fit_nsr_model(env_id, nsr_steps, n_step, delta, target, gamma, seed)
    networks = model.numpy_networks()
    rows = distance_table(env_id, networks, visits)
    return (rows, networks) if return_networks else rows


def largest(rows: list[Row], agent: str, k: int = TOP_K) -> list[Row]:
    """The ``k`` cells of largest ``D`` of one robot, largest first."""
    return sorted((r for r in rows if r.agent == agent), key=lambda r: -r.D)[:k]


def top_cells(rows: list[Row]) -> dict[str, list[Row]]:
    """Per robot, its ``TOP_K`` cells of largest ``D``, largest first."""
    return {agent: largest(rows, agent) for agent in dict.fromkeys(r.agent for r in rows)}


def write_csv(rows: list[Row], path: Path) -> Path:
    with open(path, "w", newline="") as file:
        writer = csv.writer(file)
        writer.writerow(CSV_COLUMNS)
        for r in rows:
            writer.writerow([r.agent, r.row, r.col, r.visits, f"{r.D:.6f}"])
    return path


def top_table(rows: list[Row]) -> str:
    """Per robot, its ``TOP_K`` cells of largest ``D`` and their distance to the doorway."""
    lines = [("agent", "rank", "cell", "D", "doorway distance", "visits")]
    for agent, top in top_cells(rows).items():
        for rank, r in enumerate(top, 1):
            lines.append((agent, str(rank), f"({r.row}, {r.col})", f"{r.D:.4f}", str(r.doorway_distance), str(r.visits)))
    widths = [max(len(line[i]) for line in lines) for i in range(len(lines[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths)).rstrip() for line in lines)


def median_lines(rows: list[Row], near: int = 2) -> str:
    """Per robot, the median ``D`` on the cells within ``near`` steps of the doorway and on the others."""
    lines = []
    for agent in dict.fromkeys(r.agent for r in rows):
        near_d = [r.D for r in rows if r.agent == agent and r.doorway_distance <= near]
        far_d = [r.D for r in rows if r.agent == agent and r.doorway_distance > near]
        lines.append(f"{agent}: median D {np.median(near_d):.2f} within {near} steps of the doorway, "
                     f"{np.median(far_d):.2f} elsewhere")  # fmt: skip
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------ episode
def episode_lines(episode: dict[str, Any]) -> str:
    """One line per step of :func:`greedy_episode`: each robot's cell where the step started, its ``D`` there
    and whether its expert acted (``routed``) or the team."""
    lines = []
    for t, (distances, routed) in enumerate(zip(episode["distances"], episode["routed"])):
        cells = ", ".join(f"({path[t][0]},{path[t][1]})" for path in episode["paths"])
        d = ", ".join("-" if np.isnan(x) else f"{x:.2f}" for x in distances)
        who = ", ".join("expert" if r else "team" for r in routed)
        lines.append(f"step {t}: cells {cells}  D {d}  acting {who}")
    return "\n".join(lines)


def greedy_episode(env_id: str, tau: float | None, model=None, nsr_networks=None, seed: int = 0) -> dict[str, Any]:
    """
    One greedy episode under the router in route mode (joint rule).

    :param model: a trained NSRVDN / NSRQMIX: its team acts, its router settings are used (``tau`` overrides)
    :param nsr_networks: without a model, the NSR networks of the router; the team's action is then the experts'
        own greedy action, so ``routed`` only tells where ``max_i D_i <= tau``

    :return: ``paths`` (per robot, the cells from the start to the end), ``routed`` (per robot, one bool per
        step), ``distances`` (per step, ``D`` per robot), ``team_return``
    """
    import gymnasium as gym

    from sb3_nsr.transfer import expert_router

    router = expert_router(gym.make(env_id))

    def act(obs: Any) -> np.ndarray:
        if model is not None:
            return model.predict(obs, deterministic=True)[0]
        return router.expert_q_values(router._local_obs).argmax(axis=1)

    if model is not None:
        model.configure_router(EnvMethods(router))
        if tau is not None:
            router.configure(tau=tau)
    else:
        router.set_nsr_networks(nsr_networks)
        router.configure(tau=1.0 if tau is None else tau, rule="joint")
    router.set_mode("route")
    episode = play_episode(router, act, seed)
    router.close()
    views = [episode.reset_info["local_obs"], *(info["local_obs"] for info in episode.infos)]
    paths = [list(cells) for cells in zip(*map(positions_of, views))]
    return {"paths": paths, "routed": np.array([np.asarray(info["routed"], dtype=bool) for info in episode.infos]),
            "distances": np.array([np.asarray(info["nsr_distance"]) for info in episode.infos]),
            "team_return": sum(episode.rewards), "tau": router.tau}  # fmt: skip


# ------------------------------------------------------------------------------------------------ CLI
def write_similarity(model, env_id: str, out: Path) -> Path:
    """The heatmap of ``D`` per cell of a trained NSR model (``similarity_<env>.png`` in ``out``); its path."""
    out.mkdir(parents=True, exist_ok=True)
    rows = distance_table(env_id, model.nsr_model.numpy_networks())
    vec_env = make_router_vec_env(env_id)
    layout = grid_of(vec_env).layout
    vec_env.close()
    write_csv(rows, out / f"similarity_{env_id}.csv")
    return plot_similarity(rows, layout, env_id, out / f"similarity_{env_id}.png", top_cells(rows),
                           f"NSR model of {type(model).__name__}")  # fmt: skip


# ------------------------------------------------------------------------------------------------ other tasks
def view_measure_profile(env_id: str, nsr_steps: int, n_step: int, delta: float, target: str, gamma: float,
                         seed: int) -> list[dict]:  # fmt: skip
    """
    Fit the NSR model on ``env_id`` under the experts, then the mean ``D`` of the visited agent views by the
    number its task's :class:`sb3_nsr.ViewMeasure` gives each view (predator-prey: the distance to the prey),
    binned.
    """
    import sb3_nsr
    from wrappers.nsr_router import nsr_distance

    view_measure = sb3_nsr.team_task(env_id).view_measure
    vec_env = make_router_vec_env(env_id, seed)
    router = _router(vec_env)
    model, phase = run_nsr_phase(vec_env, nsr_steps, n_step, delta, target, gamma, seed)
    views, _ = phase.collector.samples()
    distances, measured = [], []
    for i, network in enumerate(model.numpy_networks()):
        agent_views = views[:, i]
        distances.append(nsr_distance(network(agent_views)[:, 0], router.experts[i](agent_views).max(axis=-1)))
        measured.append(view_measure.measure(agent_views))
    d, values = np.concatenate(distances), np.concatenate(measured)
    rows = []
    for low, high in zip(view_measure.bins[:-1], view_measure.bins[1:]):
        inside = (values >= low) & (values < high)
        rows.append({"target": target, "n_step": n_step, "bin": f"{low:g}-{high:g}",
                     "samples": int(inside.sum()), "D_mean": float(d[inside].mean()) if inside.any() else float("nan")})  # fmt: skip
    return rows


def main_view_measure(args: argparse.Namespace, out: Path, name: str) -> int:
    rows = view_measure_profile(args.env, args.nsr_steps, args.n_step, args.delta, args.target, args.gamma, args.seed)
    path = out / f"similarity_{args.env}.csv"
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"{name:>22}  {'samples':>8}  {'mean D':>7}")
    for row in rows:
        print(f"{row['bin']:>22}  {row['samples']:>8}  {row['D_mean']:7.3f}")
    print(f"wrote {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m zoo.similarity``: write the heatmap, the CSV and the episode figure; print the top cells."""
    import sb3_nsr
    from sb3_nsr.envs.opponents import use_expert_dir
    from zoo.hyperparams import UsageError

    args = get_parser().parse_args(argv)
    try:
        import_task_modules(args.gym_packages, args.layout)
        sb3_nsr.team_task(args.env)
    except (UsageError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.expert_dir:
        use_expert_dir(args.expert_dir)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not draws_cells(args.env):
        view_measure = sb3_nsr.team_task(args.env).view_measure
        if view_measure is None:
            print(f"error: zoo.similarity draws grid worlds, and profiles D on tasks declared with a view_measure "
                  f"(PredatorPrey-v0); {args.env} is neither", file=sys.stderr)  # fmt: skip
            return 2
        return main_view_measure(args, out, view_measure.name)
    model = None
    if args.trained_agent:
        model = load_trained_agent(args.trained_agent)
        rows = distance_table(args.env, model.nsr_model.numpy_networks())
        subtitle = f"NSR model of {Path(args.trained_agent).name}"
    else:
        rows, networks = similarity_table(args.env, args.nsr_steps, args.n_step, args.delta, args.target, args.gamma,
                                          args.seed, return_networks=True)  # fmt: skip
        subtitle = f"{args.target}, N={args.n_step}, delta={args.delta}, gamma={args.gamma}, {args.nsr_steps} NSR steps, seed {args.seed}"
    vec_env = make_router_vec_env(args.env)
    grid = grid_of(vec_env)
    layout, agents = grid.layout, list(grid.possible_agents)
    vec_env.close()
    csv_path = write_csv(rows, out / f"similarity_{args.env}.csv")
    heatmap = plot_similarity(rows, layout, args.env, out / f"similarity_{args.env}.png", top_cells(rows), subtitle)

    if model is not None:
        episode = greedy_episode(args.env, args.tau, model, seed=args.seed)
        title = f"greedy episode of the trained team (tau={episode['tau']:g}), return {episode['team_return']:g}"
        labels = ("routed (expert)", "learned (team)")
    else:
        tau = 1.0 if args.tau is None else args.tau
        episode = greedy_episode(args.env, tau, nsr_networks=networks, seed=args.seed)
        title = f"experts' greedy path under the router, tau={tau:g}; return {episode['team_return']:g}"
        labels = ("max D <= tau (routed)", "max D > tau (team would act)")
    trajectory = plot_trajectory(episode, layout, agents, args.env, out / f"trajectory_{args.env}.png", title, labels)
    print(top_table(rows))
    print(median_lines(rows))
    routed = episode["routed"]
    print(f"episode: {len(routed)} steps, routed fraction {routed.mean():.3f}, team return {episode['team_return']:g}")
    if args.print_episode:
        print(episode_lines(episode))
    for path in (csv_path, heatmap, trajectory):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
