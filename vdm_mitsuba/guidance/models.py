"""The diffusion model's parts, and the one function that reads them from disk.

``load_components`` is the only code in the package that touches disk or the Hugging Face
cache; everything else takes a ``DiffusionComponents`` (so tests inject tiny in-process ones).
A hub id is found in the local cache or fetched with one short try (vdm_mitsuba.hub), so a
missing model fails in seconds with instructions instead of minutes of retries.
"""
from dataclasses import dataclass
from pathlib import Path

import torch
from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel
from transformers import CLIPTextModel, CLIPTokenizer

from ..errors import InputError
from ..hub import quiet_libraries, resolve_model
from .defaults import DEFAULT_MODEL

# Each diffusers subfolder, the file that proves it is there, and how to load it.
_PARTS = {
    "unet": ("config.json", UNet2DConditionModel.from_pretrained),
    "vae": ("config.json", AutoencoderKL.from_pretrained),
    "text_encoder": ("config.json", CLIPTextModel.from_pretrained),
    "tokenizer": ("tokenizer_config.json", CLIPTokenizer.from_pretrained),
    # SD 2.1-base ships a PNDM config; only the noise schedule (alphas_cumprod) is used here,
    # which every diffusers scheduler builds from the same betas, so read it as DDPM.
    "scheduler": ("scheduler_config.json", DDPMScheduler.from_pretrained),
}


@dataclass(frozen=True)
class DiffusionComponents:
    """A Stable-Diffusion-style latent diffusion model, as diffusers/transformers objects.

    unet        : UNet2DConditionModel, epsilon prediction, latents (B, 4, h, w)
    vae         : AutoencoderKL, images (B, 3, H, W) in [-1, 1], H = 8 h for SD
    text_encoder: CLIPTextModel, token ids (B, L) -> last hidden states (B, L, D)
    tokenizer   : CLIPTokenizer with model_max_length = L
    scheduler   : any diffusers scheduler with ``alphas_cumprod`` (T,) and a config
    """

    unet: UNet2DConditionModel
    vae: AutoencoderKL
    text_encoder: CLIPTextModel
    tokenizer: CLIPTokenizer
    scheduler: DDPMScheduler


# The diffusers-format fp32 files only: the hub repo also holds multi-GB single-file checkpoints.
_HUB_FILES = ["model_index.json", "scheduler/*", "tokenizer/*", "*/config.json",
              "text_encoder/model.safetensors", "unet/diffusion_pytorch_model.safetensors",
              "vae/diffusion_pytorch_model.safetensors"]


def _resolve(model: str) -> Path:
    return resolve_model(model, "--model", _HUB_FILES, "a diffusers folder")


def model_dtype(precision: str) -> torch.dtype:
    """The UNet's and VAE's dtype for a GuidanceConfig.precision."""
    return {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}[precision]


def load_components(model: str = DEFAULT_MODEL, device: str | torch.device = "cpu",
                    dtype: torch.dtype = torch.float32) -> DiffusionComponents:
    """Load unet, vae, text_encoder, tokenizer and scheduler from a diffusers folder or the
    local cache copy of a hub id, frozen in eval mode on ``device``.

    The UNet and VAE take ``dtype`` (float32 as the authors run; float16 on CUDA halves memory
    and time, opt-in); the text encoder stays float32, its embeddings are cast where used.
    """
    quiet_libraries()
    folder = _resolve(model)
    missing = [name for name, (marker, _) in _PARTS.items() if not (folder / name / marker).is_file()]
    if missing:
        raise InputError(f"--model {model}: the diffusers folder {folder} lacks "
                         f"{', '.join(f'{name}/{_PARTS[name][0]}' for name in missing)}; "
                         f"expected subfolders {', '.join(_PARTS)}")
    # Loading straight into the dtype lets diffusers keep any layers that must stay fp32.
    dtypes = {"unet": dtype, "vae": dtype, "text_encoder": torch.float32}
    parts = {}
    for name, (_, load) in _PARTS.items():
        kwargs = {"torch_dtype": dtypes[name]} if name in dtypes else {}
        try:
            parts[name] = load(folder / name, **kwargs)
        except (OSError, ValueError) as error:
            raise InputError(f"--model {model}: cannot load {name} from {folder / name}: "
                             f"{str(error).splitlines()[0]}") from error
    for name in dtypes:
        parts[name] = parts[name].to(device).eval().requires_grad_(False)
    return DiffusionComponents(**parts)
