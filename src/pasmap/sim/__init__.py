"""Built-in crosswalk simulator: a stand-in for the paper's PreScan driving-simulator user study.

Two same-direction lanes, a crosswalk, a bus stop; a human-driven car (five stochastic driver models),
an ego following at constant velocity, and a pedestrian who crosses, waits or stands in half of the
trials (Section III-A of Afolabi et al., 2018). See ``docs/simulator.md``.
"""

from pasmap.sim.analysis import peak_deceleration_mps2
from pasmap.sim.config import (
    PedestrianParams,
    SceneConfig,
    SceneVariation,
    StudyConfig,
    SubjectParams,
    TrafficConfig,
    default_subjects,
)
from pasmap.sim.reaction import reaction_onset_step, reaction_onset_steps
from pasmap.sim.scene import draw_scene, scene_from_episode
from pasmap.sim.simulate import simulate_study, simulate_trial, simulate_trials

__all__ = [
    "PedestrianParams",
    "SceneConfig",
    "SceneVariation",
    "StudyConfig",
    "SubjectParams",
    "TrafficConfig",
    "default_subjects",
    "draw_scene",
    "peak_deceleration_mps2",
    "reaction_onset_step",
    "reaction_onset_steps",
    "scene_from_episode",
    "simulate_study",
    "simulate_trial",
    "simulate_trials",
]
