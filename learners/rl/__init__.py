"""Pursuer deep RL against the loop evader (thesis chapter 5), one module per job, in reading order:
``task`` (the task files and their states), ``episodes`` (the batched loop game, the behaviour
rules, returns and loss), ``ceiling`` (the exact best response), ``config`` (the run
configuration), ``ppo`` (the PPO variant), ``train`` (the training loop), ``evaluate`` (the
thesis' complementary evaluation, ``pe-game rl-eval``) and ``cli`` (``pe-game train rl``)."""
