"""The model registry: every model the scenes can name (forms.models.MODELS[name])."""
from forms.models import (cahn_hilliard, gas_liquid, liquid_solid, poromechanics, three_phase,
                          three_phase_poromechanics)
from forms.models.base import Forms, Model

MODELS = {m.MODEL.name: m.MODEL for m in (gas_liquid, three_phase, liquid_solid, cahn_hilliard, poromechanics,
                                           three_phase_poromechanics)}
for m in (three_phase.MODEL_LOCAL, three_phase_poromechanics.MODEL_LOCAL):
    MODELS[m.name] = m

__all__ = ["MODELS", "Forms", "Model"]
