"""Networks of both players distilled from the exact solution of the game.

placeholder
"""
