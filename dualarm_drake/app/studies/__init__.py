"""Studies beyond the paper, one command each: ``dualarm study NAME``.

A study file (``diagrams/studies.yaml``) holds named studies, each tagged with its kind
(``name: !Pareto {...}``), loaded with Drake's ``yaml_load_typed`` into the tagged union
``kinds.StudyConfig`` and validated like scenarios (unknown keys and bad values are errors
naming the field). One module per kind, each with its config, ``check``, ``plan`` (the runs)
and ``analyze`` (plain data: rows, fronts, intervals; its figures are drawn by
``report.study_report``):

- ``pareto`` (``!Pareto``): SMIC(sgn) and MSMIC(tanh) at matched switching amplitude,
  chattering against tracking, one Pareto front per law; on the circle or, with
  ``axes: disturbance``, under the joint-2 disturbance.
- ``monte_carlo`` (``!MonteCarlo``): seeded draws of the scenario's uncertainty
  (``scenario.stochastic``) per controller, the success rate and the empirical CDFs of the
  metrics.
- ``sensitivity`` (``!Sensitivity``): internal-force settling time and path error against
  K_eId, M_m and B_m on the squeeze axis, and the stability boundary in M_m bisected at
  each K_eId against the derived limit (``model.squeeze_loop.critical_mass``), in stages.

Shared: ``common`` (the common fields, the planned run, planning helpers), ``kinds`` (the
study file, a kind's module looked up from its config type), ``running`` (the runner,
resume, ``study.json`` and ``summary.md``) and ``docs`` (the ``--docs`` copy and RESULTS.md's
"Beyond the paper").
"""

from dualarm_drake.app.studies.common import PlannedRun
from dualarm_drake.app.studies.docs import (
    DOC_STUDIES,
    beyond_the_paper_section,
    copy_to_docs,
    doc_names,
)
from dualarm_drake.app.studies.kinds import STUDIES_FILE, StudyConfig, kind_of, load_study, plan
from dualarm_drake.app.studies.monte_carlo import MonteCarlo
from dualarm_drake.app.studies.pareto import Pareto
from dualarm_drake.app.studies.running import run_study
from dualarm_drake.app.studies.sensitivity import Sensitivity

__all__ = [
    "DOC_STUDIES", "STUDIES_FILE", "MonteCarlo", "Pareto", "PlannedRun", "Sensitivity",
    "StudyConfig", "beyond_the_paper_section", "copy_to_docs", "doc_names", "kind_of",
    "load_study", "plan", "run_study",
]
