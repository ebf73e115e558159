"""The paper's experiments, one module each (CleanRL style: settings at the top, reads top
to bottom): :mod:`~wnchl.experiments.rq1` (NcHL vs HL), :mod:`~wnchl.experiments.rq2`
(WNcHL vs NcHL, the M_w trend), :mod:`~wnchl.experiments.rq3` (PCA trajectories) and
:mod:`~wnchl.experiments.memory` (Table 1 and export sizes). Shared pieces:
:mod:`~wnchl.experiments.common` (budgets, runs, files), :mod:`~wnchl.experiments.stats`
(TOST, Mann-Whitney U) and :mod:`~wnchl.experiments.plots` (matplotlib figures).

Run them with ``wnchl experiment rq1|rq2|rq3|memory --budget tiny|small|paper --out DIR``
or call ``module.run(budget, out, execution, settings)``.
"""
