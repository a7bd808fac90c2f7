"""rl-baselines3-zoo style commands for sb3-nsr: train, enjoy, optimize, plot, benchmark."""
