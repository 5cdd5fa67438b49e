# Urban air mobility hub (paper §V-B): three vertiports A, B, C share the hub's
# landing capacity.  One minute is one game step; each minute at most one landing request
# arrives (at A, B or C, or none), with probabilities p = [q_A, q_B, q_C, q_none].
# Documented in docs/uam.md ("Model and parameters").
hub:
  max_requests: 4        # R: the environment sends a request only while < R are outstanding
  max_landings: 2        # M: a landing is granted only while < M aircraft are landing
  landing_minutes: 3     # a granted aircraft occupies the hub's airspace for 3 minutes
  age_cap: 6             # per vertiport, minutes since its goal was last met, capped here
  diversion_minutes: 15  # a request finding R outstanding is diverted and charged this delay

# Three representative instantiations of the runtime information p (sum to 1).
candidates:
  - [0.10, 0.10, 0.10, 0.70]   # off-peak: light, even traffic
  - [0.40, 0.10, 0.10, 0.40]   # rush at A
  - [0.10, 0.40, 0.10, 0.40]   # rush at B

# The documented strategy search used for "optimal" (docs/uam.md, "Synthesis").
search:
  weight_step: 0.1       # priority weights w on the simplex grid of this step
  patience: [2, 3, 4, 5, 6]   # a vertiport waiting >= this many minutes is served first
  scores: [count, age]   # priority score w_i * queue length, or w_i * head waiting time
  cost_grid: 0.05        # tau evaluates C(rho_i, p_hat) exactly at p_hat rounded to this grid

# Which reading of the paper's cost max_i q_i·delay_i the strategies minimise (docs/uam.md):
# expected = stationary expected delay (diversions charged H), worst_case = the paper's
# worst case over environment plays, delay_i = the longest run of minutes V_i is unserved.
cost: expected

# Exact synthesis (docs/uam.md, "Exact synthesis"): the bounded-wait safety game with the
# counter of vertiport i capped at d_i, its occupation LP; every d_i starts at d_start, and
# each step raises the d_i that the LP optimum reaches until the value meets the
# liveness-free bound or stops improving.
exact:
  d_start: 8
  d_max: 48              # safety cap only (the changed p of the experiment needs d_A = 33)
  tolerance: 1.0e-6      # met: LP value <= bound * (1 + tolerance)
  stall_tolerance: 0.001 # stopped improving: each of the last stall_steps raises lowered
  stall_steps: 2         #   the LP value by less than this (relative)
  growth: 0.5            # a raised d_i grows by max(1, ceil(growth * (d_i - age_cap)))
  worst_case_cap: 16     # worst_case: every bound d_i is searched in 0..this

# The Fig.-4 experiment (`rsr uam`).
experiment:
  minutes: 600
  runs: 100
  seed: 20240605
  initial: 0                          # true p = candidates[0] for t < change_at
  change_at: 150
  changed: [0.05, 0.50, 0.15, 0.30]   # t in [change_at, return_at): no candidate
  return_at: 400                      # back to candidates[initial]
  forgetting: 0.97                    # Dirichlet counts decay by this factor per minute
  prior: [0.5, 0.5, 0.5, 0.5]         # Dirichlet prior pseudo-counts (A, B, C, none)
  window: 15                          # minutes of the moving average in the plot
