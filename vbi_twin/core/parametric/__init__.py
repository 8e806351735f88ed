"""
The paper's parametric studies (section 3.3) in the core: what to run and how to read it.

:mod:`.spec` (study definitions, cases, grids), :mod:`.plan` (variants, cases, work chunks),
:mod:`.run` (one case to one row), :mod:`.analysis` (curves, mapping metrics, roughness
statistics), :mod:`.paper` (our numbers beside the paper's) and :mod:`.distress` (the
settlement study: series and AASHTO crossings).  The shell that runs many
cases, draws the figures and writes the report is :mod:`vbi_twin.study`.
"""

from vbi_twin.core.parametric.analysis import (curves, mapping_metrics, MappingMetrics,
                                               MONOTONE_TOLERANCE, PAPER_AMPLITUDE, PAPER_BAND,
                                               percentile95, roughness_summary,
                                               variant_curve)
from vbi_twin.core.parametric.distress import (any_tyres, DEFAULT_SLAB_LENGTHS,
                                               DEFAULT_VOIDS, limit_crossing, settlement_plan,
                                               VOID_SETTLEMENT, without_tyres)
from vbi_twin.core.parametric.paper import Comparison, paper_comparison
from vbi_twin.core.parametric.plan import (diagnostic_variants, estimated_cost, history_values,
                                           mapping_variants, MAX_CHUNK, plan_chunks,
                                           plan_study, roughness_base, sides_differ,
                                           soil_label,
                                           speed_variants, structure_key, with_speed)
from vbi_twin.core.parametric.run import run_case, run_chunk, side_columns
from vbi_twin.core.parametric.spec import (AASHTO_LIMIT, Case, CaseResult, DEFAULT_CLASSES,
                                           DEFAULT_DEPTHS, DEFAULT_ROUGH_PATCH, DEFAULT_RUN_IN,
                                           DEFAULT_SEEDS, DIAGNOSTIC_SOIL_MODULUS, grid,
                                           HL93_NOMINAL_LOADS, KMH_PER_MS, PAPER_SPEEDS_KMH,
                                           parse_speeds, parse_values, run_key, SPECS,
                                           STUDY_NAMES, StudyPlan, StudySpec, Variant)

__all__ = [
    'AASHTO_LIMIT', 'Case', 'CaseResult', 'Comparison', 'DEFAULT_CLASSES', 'DEFAULT_DEPTHS',
    'DEFAULT_ROUGH_PATCH', 'DEFAULT_RUN_IN', 'DEFAULT_SEEDS', 'DEFAULT_SLAB_LENGTHS',
    'DEFAULT_VOIDS', 'DIAGNOSTIC_SOIL_MODULUS', 'VOID_SETTLEMENT', 'any_tyres',
    'limit_crossing', 'settlement_plan', 'side_columns', 'sides_differ', 'without_tyres',
    'HL93_NOMINAL_LOADS', 'KMH_PER_MS', 'MAX_CHUNK', 'MONOTONE_TOLERANCE', 'MappingMetrics',
    'PAPER_AMPLITUDE', 'PAPER_BAND', 'PAPER_SPEEDS_KMH', 'SPECS', 'STUDY_NAMES', 'StudyPlan',
    'StudySpec', 'Variant', 'curves', 'diagnostic_variants', 'estimated_cost', 'grid',
    'history_values', 'mapping_metrics', 'mapping_variants', 'paper_comparison',
    'parse_speeds', 'parse_values', 'percentile95', 'plan_chunks', 'plan_study',
    'roughness_base', 'roughness_summary', 'run_case', 'run_chunk', 'run_key', 'soil_label',
    'speed_variants', 'structure_key', 'variant_curve', 'with_speed',
]
