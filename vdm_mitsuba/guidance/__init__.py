"""Text guidance for VDM sculpting: Stable Diffusion score distillation on normal maps.

    components = load_components("stabilityai/stable-diffusion-2-1-base", "cuda", torch.float16)
    loss_term = make_guidance("se-sds", components, "a dragon horn++")
    loss = loss_term(step)          # step: vdm_mitsuba.loop.Step

``tiny_components(seed)`` gives random SD-shaped components for tests and dry runs.
"""
import os

# Library chatter (optional-backend notices, weight-loading bars) is noise on an artist's terminal.
for _name in ("TRANSFORMERS_VERBOSITY", "DIFFUSERS_VERBOSITY"):
    os.environ.setdefault(_name, "error")
os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")

from .models import DEFAULT_MODEL, DiffusionComponents, load_components, model_dtype
from ..config import NEGATIVE_PROMPT, TEMPLATE
from .sds import (CSD, MAX_CFG_SCALE, SDS, ScoreDistillation, check_inputs, distillation_loss,
                  make_guidance, sample_timestep, timestep_bounds)
from .tiny import tiny_components

__all__ = ["CSD", "DEFAULT_MODEL", "DiffusionComponents", "MAX_CFG_SCALE",
           "NEGATIVE_PROMPT", "SDS", "ScoreDistillation", "TEMPLATE", "check_inputs", "distillation_loss",
           "load_components", "make_guidance", "model_dtype", "sample_timestep", "tiny_components",
           "timestep_bounds"]
