"""The parts of the batched torch QP solver; :func:`locojump.controllers.qp_solver.solve_qp` composes them.

``linalg`` (batched products and graph-capturable factorisations), ``scaling`` (Ruiz equilibration),
``ipm`` (the interior point), ``polish`` (active-set polishing) and ``status`` (per-element outcomes, KKT
residuals, infeasibility certificates).
"""
