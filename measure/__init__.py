"""The measuring tools behind BENCHMARKS.md, apart from the user's commands in ``zoo``: steps to solve a grid
world (``steps_to_solve``), where an update's time goes (``throughput``, ``throughput_probe``), the routed
experts' agreement with the team over training (``expert_agreement``), the bare tasks' speed (``env_speed``) and
whether a change leaves a run's weights as they were (``same_learning``).
Each is run as ``python -m measure.<tool>``; they use the commands' parts, and no command imports them."""
