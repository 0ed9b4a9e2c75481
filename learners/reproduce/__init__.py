"""``pe-game reproduce``: the thesis pipeline end to end, side by side with the thesis' numbers.

:mod:`.budget` says how much work each step gets, :mod:`.steps` holds the step functions,
:mod:`.plan` lays out and runs the steps, :mod:`.pipeline` caches and runs them, :mod:`.report`
turns their results into the report and :mod:`.cli` is the command.
"""
