"""Adapters of the game rules (:mod:`pe_game.game`) to the RL APIs.

* :mod:`pe_game.envs.parallel` -- :class:`TrackingEnv`, the PettingZoo ``ParallelEnv`` with the
  ordered step (and its AEC view, ``env()``);
* :mod:`pe_game.envs.two_pursuers` -- :class:`TwoPursuerEnv`, the same for one evader and two
  pursuers (``pursuer_0``, ``pursuer_1``, both moving after the evader);
* :mod:`pe_game.envs.continuous` -- :class:`ContinuousTrackingEnv`, ``TrackingEnv`` with Box
  actions ``(r, phi)``;
* :mod:`pe_game.envs.single_agent` -- one side as a ``gymnasium.Env`` against a fixed policy;
* :mod:`pe_game.envs.batched` -- many games at once as a torchrl ``EnvBase``.
"""
