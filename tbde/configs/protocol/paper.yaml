# The paper's protocol (section 6.1): 100 random maps, 10 runs each with random starts,
# teams of 2, 3 and 4, communication 5 m and 8 m, constant 1 m/s.
defaults:
  - quick
  - _self_
methods: [nearest_frontier, next_best_view, planning_based, coordinated_utility, assignment]
team_sizes: [2, 3, 4]
comm_ranges_m: [5.0, 8.0]
n_maps: 100
runs: 10
