"""Reference trajectories (report section II): SRB planning model, pronk/trot/stand primitives,
eq. (6) transitions, YAML sequences with terrain, a random sampler, a padded tensor library and a
contact-aware tracker for parallel envs."""

from locojump.reference.builder import (
    Reference,
    ReferenceConfig,
    build_reference,
    build_references,
    check_sequence,
)
from locojump.reference.library import ACC, OMEGA, POS, RPY, STATE_DIM, STATE_SLICES, VEL, ReferenceLibrary
from locojump.reference.pronk import PronkParams, plan_pronk, pronk
from locojump.reference.sampler import SamplerConfig, sample_sequences
from locojump.reference.segment import CONTROL_DT, Segment
from locojump.reference.sequence import SequenceError, SequenceSpec, load_sequence, parse_sequence
from locojump.reference.srb import PlanningModel, planning_model_from_go2
from locojump.reference.terrain import Terrain
from locojump.reference.tracker import ReferenceTracker
from locojump.reference.trot import TrotParams, stand, trot

__all__ = [
    "ACC", "CONTROL_DT", "OMEGA", "POS", "RPY", "STATE_DIM", "STATE_SLICES", "VEL",
    "PlanningModel", "PronkParams", "Reference", "ReferenceConfig", "ReferenceLibrary", "ReferenceTracker",
    "SamplerConfig", "Segment", "SequenceError", "SequenceSpec", "Terrain", "TrotParams",
    "build_reference", "build_references", "check_sequence", "load_sequence", "parse_sequence",
    "plan_pronk", "planning_model_from_go2", "pronk", "sample_sequences", "stand", "trot",
]
