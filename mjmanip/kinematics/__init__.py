"""Kinematics on MuJoCo: the site Jacobian (one home), inverse kinematics, performance indices.

* :mod:`~mjmanip.kinematics.site` — :class:`SiteKinematics` and the batched MuJoCo pass;
* :mod:`~mjmanip.kinematics.dls` — damped least squares on batches, pose targets and errors;
* :mod:`~mjmanip.kinematics.ik` — :class:`IKSolver` (DLS with branches; the thesis' EvoNorm IK);
* :mod:`~mjmanip.kinematics.indices` — the thesis' indices on J and M arrays [D §2.4];
* :mod:`~mjmanip.kinematics.homogenization` — the characteristic length [D §2.2.5];
* :mod:`~mjmanip.kinematics.index_evaluator` — :class:`IndexEvaluator` on a MuJoCo model.
"""
from .dls import IKTarget, dls_solve, ik_target
from .homogenization import CharacteristicLength, characteristic_length, thesis_condition_number
from .ik import IKResult, IKSolution, IKSolver, solve_ik, solve_ik_evonorm
from .index_evaluator import IndexEvaluator, IndexReport, evaluate_indices
from .indices import INDICES, THESIS_INDICES, IndexSpec
from .site import SiteKinematics, site_kinematics

__all__ = ["IKTarget", "dls_solve", "ik_target", "CharacteristicLength", "characteristic_length",
           "thesis_condition_number", "IKResult", "IKSolution", "IKSolver", "solve_ik", "solve_ik_evonorm",
           "IndexEvaluator", "IndexReport", "evaluate_indices", "INDICES", "THESIS_INDICES", "IndexSpec",
           "SiteKinematics", "site_kinematics"]
