"""Benchmarks behind ``pe-game bench NAME``: each a ``run(args) -> dict`` (JSON-able).

``pe_game``'s own are listed in :data:`BENCHMARKS`; other packages add theirs through the
entry-point group ``pe_game.benchmarks`` (value ``module:function``).
"""

BENCHMARKS = {
    "solver": "pe_game.benchmarks.solver:run",
    "evaluate": "pe_game.benchmarks.evaluate:run",
    "exploit": "pe_game.benchmarks.exploit:run",
    "env": "pe_game.benchmarks.env:run",
    "two-pursuers": "pe_game.benchmarks.two_pursuers:run",
    "rules": "pe_game.benchmarks.rules:run",
    "slip": "pe_game.benchmarks.slip:run",
    "continuous": "pe_game.benchmarks.continuous:run",
}
