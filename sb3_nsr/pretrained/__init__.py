"""
The shipped policies, package data: one folder per env id, ``<env-id>/<env-id>.zip`` (an SB3 ``DQN``) with a
``metadata.yml`` beside it (how it was trained and how good it is). ``python -m zoo.train_experts`` writes them.
"""
