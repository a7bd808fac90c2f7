"""Parts shared by the team algorithms: agent networks, the team policy, the value-decomposition learner."""
