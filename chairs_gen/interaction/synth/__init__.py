"""Synthetic interactions: pose programs solved by batched optimisation through the body model."""

from chairs_gen.interaction.synth.engine import SynthConfig, Synthesizer, SynthResult, applicable_programs, sample_states
from chairs_gen.interaction.synth.programs import PROGRAMS, Contact, Program, applicable

__all__ = ["PROGRAMS", "Contact", "Program", "SynthConfig", "SynthResult", "Synthesizer", "applicable", "applicable_programs",
           "sample_states"]
