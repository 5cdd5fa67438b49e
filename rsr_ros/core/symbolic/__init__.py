"""The symbolic (BDD) GR(1) engine: the spec IR (``spec``), its BDD encoding (``encode``),
the nested fixpoint and strategies (``gr1``), the independent checker (``check``) and the
conversion to an explicit game for small specs (``explicit``); docs/gr1_symbolic.md."""
