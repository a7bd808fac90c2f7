"""
The names that tasks, wrappers, buffers and algorithms pass each other, defined once (``docs/design.md``).

A task writes the first two into ``infos[agent]`` (the task contract: a task of your own writes them as these
strings); :class:`wrappers.JointEnv` stacks them into the team's ``info``; :class:`wrappers.NSRRouter` adds the
rest, and the transfer learners and their replay buffers read them.
"""

# Written by a task, per agent.
LOCAL_OBS = "local_obs"  #: the agent's local view: what its single-agent source task would show it
FINISHED = "finished"  #: the agent's own episode is over although it stays in the task (a robot on its goal)

# Written by the joint adapter, per team step.
REWARDS = "rewards"  #: per-agent rewards
AGENTS_DONE = "agents_done"  #: per agent: its own episode is over
AGENTS_TERMINATED = "agents_terminated"  #: per agent: it ended by termination, not truncation

# Written by the router.
EXECUTED_ACTION = "executed_action"  #: the joint action executed: what a replay buffer stores
ROUTED = "routed"  #: per agent: its action came from its expert
NSR_DISTANCE = "nsr_distance"  #: per agent: D = |R(s_i) - q_i(s_i, pi_i(s_i))| (route mode)
EXPERT_VALUES = "expert_values"  #: per agent: max_a q_i(s_i, a) at the step's start state
EXPERT_Q_EXECUTED = "expert_q_executed"  #: per agent: q_i(s_i, executed a_i)
EXPERT_LEAD = "expert_lead"  #: per agent: how far its expert's greedy action leads its next best there (NaN: done)
START_LOCAL_OBS = "start_local_obs"  #: the local views the step started from (the NSR phase fits on them)
START_EXPERT_Q_VALUES = "start_expert_q_values"  #: per agent: q_i(s_i, .) at the step's start state (the NSR phase)
FINAL_EXPERT_VALUES = "final_expert_values"  #: at an episode's end: max_a q_i at the last state
NEXT_ROUTED = "next_routed"  #: per agent: the router will hand it to its expert at the state reached
NEXT_EXPERT_ACTION = "next_expert_action"  #: per agent: its expert's greedy action at the state reached

# The router's modes and routing rules.
ROUTE, EXPERTS, TEAM = "route", "experts", "team"
MODES = (ROUTE, EXPERTS, TEAM)
JOINT, PER_AGENT = "joint", "per_agent"
RULES = (JOINT, PER_AGENT)
