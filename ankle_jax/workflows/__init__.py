"""Workflows: what a user runs on cubes (sweeps into them, best designs, refinement, fronts, slices).

Each takes a cube path (or an open cube) and returns a named result; none draws or prints.
"""

from ankle_jax.workflows._best import BestDesigns as BestDesigns
from ankle_jax.workflows._best import LIMIT_RATIO as LIMIT_RATIO
from ankle_jax.workflows._best import best_designs as best_designs
from ankle_jax.workflows._best import design_text as design_text
from ankle_jax.workflows._best import flag_text as flag_text
from ankle_jax.workflows._best import recommend as recommend
from ankle_jax.workflows._explore import ExplorationTable as ExplorationTable
from ankle_jax.workflows._explore import exploration_table as exploration_table
from ankle_jax.workflows._feasibility import axis_index as axis_index
from ankle_jax.workflows._feasibility import default_y as default_y
from ankle_jax.workflows._feasibility import feasibility_slice as feasibility_slice
from ankle_jax.workflows._feasibility import parse_fix as parse_fix
from ankle_jax.workflows._pareto import DEFAULT_OBJECTIVES as DEFAULT_OBJECTIVES
from ankle_jax.workflows._pareto import ParetoFront as ParetoFront
from ankle_jax.workflows._pareto import front_values as front_values
from ankle_jax.workflows._pareto import pareto_front as pareto_front
from ankle_jax.workflows._refine import NotStoredError as NotStoredError
from ankle_jax.workflows._refine import RefinedCube as RefinedCube
from ankle_jax.workflows._refine import refine_cube as refine_cube
from ankle_jax.workflows._report import ReportContents as ReportContents
from ankle_jax.workflows._report import report_contents as report_contents
from ankle_jax.workflows._sweep import Interrupted as Interrupted
from ankle_jax.workflows._sweep import SweepResult as SweepResult
from ankle_jax.workflows._sweep import without_directories as without_directories
from ankle_jax.workflows._space import sweep as sweep
from ankle_jax.workflows._gaitset import SetBest as SetBest
from ankle_jax.workflows._gaitset import best_for_set as best_for_set
from ankle_jax.workflows._gaitset import refine_set as refine_set
from ankle_jax.workflows._gaitset import SetRefined as SetRefined
from ankle_jax.workflows._gaitset import set_answers as set_answers
from ankle_jax.workflows._gaitset import SetAnswers as SetAnswers
from ankle_jax.workflows._gaitset import set_json as set_json
from ankle_jax.workflows._gaitset import set_objective as set_objective
from ankle_jax.workflows._gaitset import set_row_design as set_row_design
from ankle_jax.workflows._gaitset import set_pareto_front as set_pareto_front
from ankle_jax.workflows._gaitset import SetSweepResult as SetSweepResult
from ankle_jax.workflows._gaitset import sweep_set as sweep_set
from ankle_jax.workflows._gaitset import sweep_set_to as sweep_set_to
from ankle_jax.workflows._gaitset import SET_DEFAULT_OBJECTIVES as SET_DEFAULT_OBJECTIVES
from ankle_jax.workflows._drives import DRIVE_BY as DRIVE_BY
from ankle_jax.workflows._drives import DEFAULT_DRIVE_OBJECTIVES as DEFAULT_DRIVE_OBJECTIVES
from ankle_jax.workflows._drives import DriveBest as DriveBest
from ankle_jax.workflows._drives import drive_best as drive_best
from ankle_jax.workflows._drives import drive_pareto as drive_pareto
from ankle_jax.workflows._drives import sweep_drives_to as sweep_drives_to
from ankle_jax.workflows._drives import refine_drives as refine_drives
from ankle_jax.workflows._report_drives import DriveReportContents as DriveReportContents
from ankle_jax.workflows._report_drives import drive_binding as drive_binding
from ankle_jax.workflows._report_drives import drive_report_contents as drive_report_contents
from ankle_jax.workflows._drives import default_objectives as default_objectives
