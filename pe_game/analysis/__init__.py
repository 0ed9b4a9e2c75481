"""What is measured on games: scenario files, their evaluation, exact exploitability, reports.

* :mod:`pe_game.analysis.scenario` -- scenario files (game, policies, start states, output);
* :mod:`pe_game.analysis.evaluate` -- play a scenario, confusion matrices against ``E``;
* :mod:`pe_game.analysis.exploit` -- exact best responses and exploitability;
* :mod:`pe_game.analysis.report` -- Markdown / JSON reports;
* :mod:`pe_game.analysis.plots` -- every figure, with the one matplotlib set-up.
"""
