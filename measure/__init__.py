"""The measuring tools behind BENCHMARKS.md, apart from the user's commands in ``zoo``: steps to solve a grid
world (``steps_to_solve``), where an update's time goes (``throughput``, ``throughput_probe``), the routed
experts' agreement with the team over training (``expert_agreement``) and the bare tasks' speed (``env_speed``).
Each is run as ``python -m measure.<tool>``; they use the commands' parts, and no command imports them."""
