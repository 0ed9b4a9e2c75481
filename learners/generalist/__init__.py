"""Map-conditioned networks of both players that play maps they were not trained on.

One :class:`~learners.generalist.model.MapNet` per player reads the map as an occupancy raster
padded to a fixed size, what each player's subcell sees, both positions and their offsets inside
the subcell (:mod:`~learners.generalist.model`), and returns its action logits.

* :mod:`~learners.generalist.training`: the rows of a multi-map data set
  (:mod:`learners.multimap`: cell and shifted-lattice games, exact optimal action sets) without
  the trivial ones (every legal action optimal); an epoch is ``steps`` Adam steps per network on
  uniform minibatches with the distillation loss ``-log P(optimal set)``
  (:func:`learners.distill.targets.set_loss`: every optimal action is accepted); then both networks
  are measured exactly (:func:`learners.distill.measure.measure`, cell game) on the validation
  maps, and ``best/`` keeps the epoch of the lowest mean NashConv. Validation maps and the
  evaluation's held-out and thesis maps must not be training maps (checked by map digest).
* :mod:`~learners.generalist.measure`: the evaluation figures per map and per set of maps.
* :mod:`~learners.generalist.policy`: the policy kind ``generalist``.

**Files** (``out``, default ``runs/generalist/DATA-nN``): ``run.json``, ``curve.csv`` /
``curve.png`` (validation NashConv against wall time), ``best/evader.safetensors`` and
``best/pursuer.safetensors``, ``eval.json`` / ``eval.md`` (the command's evaluation).
"""
