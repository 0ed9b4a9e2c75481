"""Thesis numbers the tests compare against (transcribed from the thesis, Tables 4.4 / C.1)."""

# (map, res) -> (evader data-set size = visible states, pursuer data-set size)
DATASETS = {
    ("env1", 1): (1209, 1425), ("env1", 2): (19232, 21052), ("env1", 3): (97237, 103497),
    ("env2", 1): (4200, 4744), ("env2", 2): (67480, 72084), ("env2", 3): (342684, 358556),
    ("env3", 1): (27195, 31027), ("env3", 2): (429806, 464801),
    ("env4", 1): (3692, 5028), ("env4", 2): (55994, 69620),
}
FREE_CELLS = {
    ("env1", 1): 45, ("env1", 2): 180, ("env1", 3): 405,
    ("env2", 1): 104, ("env2", 2): 416, ("env2", 3): 936,
    ("env3", 1): 203, ("env3", 2): 812,
    ("env4", 1): 148, ("env4", 2): 592,
}
# classic ("interior") visibility at res 1, from the released maps: (evader, pursuer) sizes
INTERIOR_RES1 = {"env3": (27219, 31044), "env4": (3726, 5055)}
# infinite states on env3 res 1 with / without the pursuer's stay move (released program: 5608)
ENV3_INFINITE = {True: 5626, False: 5608}
# eq. 4.1 sample sizes, thesis section 4.3
SIMULATIONS = {
    ("env1", 1): 292, ("env1", 2): 377, ("env1", 3): 383,
    ("env2", 1): 353, ("env2", 2): 382, ("env2", 3): 382,
    ("env3", 1): 379, ("env3", 2): 384,
    ("env4", 1): 349, ("env4", 2): 382,
}
