"""Paper maths (§II–IV): games, GR(1) solvers, checker, optimal synthesis, costs, polytopes,
switching — no I/O."""
