"""Score distillation on rendered normal maps: SDS, SE-SDS (Text2VDM) and CSD.

Each guidance is a loss term (``vdm_mitsuba.loop.LossTerm``): it reads ``step.normals``
(N, R, R, 3) in [0, 1], encodes them with the VAE, noises the latents at one timestep for the
whole batch, asks the UNet for noise predictions under a few text embeddings and turns them
into a gradient on the latents. It never differentiates through the UNet.
"""
import math

import torch
import torch.nn.functional as F

from ..diffusion import DEFAULT_MODEL, NEGATIVE_PROMPT
from ..errors import InputError, say
from ..step import Step
from ..wording import Words, bare
from . import prompts
from .models import DiffusionComponents


def timestep_bounds(progress: float) -> tuple[float, float]:
    """(low, high) timestep fractions at ``progress`` = iteration / iterations in [0, 1].

    Text2VDM's release anneals both ends as f(p) = start - (start - end) sqrt(p): the low end
    0.3 -> 0.2 and the high end 0.98 -> 0.5, so early steps see heavy noise (coarse shape) and
    late ones light noise (detail), the drop fastest at the start.
    """
    def anneal(start: float, end: float) -> float:
        return start - (start - end) * math.sqrt(progress)
    return anneal(0.3, 0.2), anneal(0.98, 0.5)


def sample_timestep(progress: float, num_train_timesteps: int,
                    generator: torch.Generator) -> int:
    """One timestep for the whole batch, uniform on the integers of the annealed range."""
    low, high = timestep_bounds(progress)
    low, high = int(num_train_timesteps * low), int(num_train_timesteps * high)
    return int(torch.randint(low, high + 1, (1,), generator=generator, device=generator.device))


def distillation_loss(latents: torch.Tensor, grad: torch.Tensor) -> torch.Tensor:
    """Scalar loss whose gradient w.r.t. ``latents`` is exactly ``grad`` (both (N, 4, h, w)).

    With target = (latents - grad) held constant, d/dz 0.5 ||z - target||^2 = z - target = grad
    (threestudio's form of SDS's skipped UNet Jacobian). Summed, not averaged over the batch,
    so each view gets the full gradient, as with the authors' SpecifyGradient; their gradient
    clip (norm 20 on u) was tuned for that scale.
    """
    latents = latents.float()
    target = (latents - grad).detach()
    return 0.5 * ((latents - target) ** 2).sum()


class ScoreDistillation:
    """Shared machinery; subclasses say which embeddings to use and how to combine the UNet's
    noise predictions into a direction.

    embeddings: (K, L, D) text embeddings, one UNet pass each per view (the CFG batch).
    """

    def __init__(self, components: DiffusionComponents, embeddings: torch.Tensor,
                 cfg_scale: float):
        self.unet, self.vae = components.unet, components.vae
        self.weights = components.weights
        # The encoder's backward would keep every activation of N views at 512 px (most of a
        # paper-settings iteration's 16+ GB on the CPU). Checkpointing keeps the block inputs
        # and recomputes the rest in backward (the same numbers, one more encoder pass);
        # slicing encodes, and so recomputes, one view at a time.
        self.vae.enable_gradient_checkpointing()
        self.vae.enable_slicing()
        self.embeddings = embeddings.to(self.unet.device, self.unet.dtype)
        self.alphas_cumprod = components.scheduler.alphas_cumprod.float()
        self.add_noise = components.scheduler.add_noise
        self.num_train_timesteps = components.scheduler.config.num_train_timesteps
        self.cfg_scale = cfg_scale
        vae_factor = 2 ** (len(self.vae.config.block_out_channels) - 1)
        self.resolution = self.unet.config.sample_size * vae_factor  # 512 for SD 2.1-base

    def encode(self, normals: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """(N, R, R, 3) float32 in [0, 1] -> (N, 4, h, w) latents in the model's dtype,
        differentiable; one posterior sample drawn from ``generator``."""
        images = normals.permute(0, 3, 1, 2)
        if images.shape[-1] != self.resolution:
            images = F.interpolate(images, (self.resolution,) * 2, mode="bilinear",
                                   align_corners=False)
        images = images.to(self.vae.device, self.vae.dtype) * 2 - 1
        posterior = self.vae.encode(images).latent_dist
        return posterior.sample(generator=generator) * self.vae.config.scaling_factor

    def direction(self, eps: torch.Tensor, noise: torch.Tensor, progress: float) -> torch.Tensor:
        """eps (K, N, 4, h, w) float32 predictions, one per embedding; noise (N, 4, h, w)."""
        raise NotImplementedError

    @torch.no_grad()
    def latent_grad(self, latents: torch.Tensor, generator: torch.Generator,
                    progress: float) -> tuple[torch.Tensor, int]:
        """(grad (N, 4, h, w) float32, timestep): w(t) * direction, w(t) = 1 - alpha_bar_t,
        non-finite entries zeroed. Draws the timestep, then the noise, from ``generator``."""
        t = sample_timestep(progress, self.num_train_timesteps, generator)
        noise = torch.randn(latents.shape, generator=generator, device=generator.device)
        noise = noise.to(latents.device)
        count = len(self.embeddings)
        timesteps = torch.full((count * len(latents),), t, device=latents.device)
        noisy = self.add_noise(latents.float(), noise, timesteps[: len(latents)])
        eps = self.unet(torch.cat([noisy.to(latents.dtype)] * count), timesteps,
                        encoder_hidden_states=self.embeddings.repeat_interleave(len(latents), 0)
                        ).sample.float().view(count, *latents.shape)
        grad = (1 - self.alphas_cumprod[t]) * self.direction(eps, noise, progress)
        # A NaN or inf from an fp16 UNet would poison Adam's moments for good: drop it.
        return torch.nan_to_num(grad, nan=0.0, posinf=0.0, neginf=0.0), t

    def __call__(self, step: Step) -> torch.Tensor:
        """The loss for this iteration's renders; its gradient reaches ``step.normals``."""
        if self.weights:  # said as guidance starts, after every input check: a refusal stays one line
            say(self.weights)
            self.weights = ""
        latents = self.encode(step.normals, step.generator)
        grad, _ = self.latent_grad(latents.detach(), step.generator, step.progress)
        return distillation_loss(latents, grad)


class SDS(ScoreDistillation):
    """SDS (DreamFusion) with classifier-free guidance; SE-SDS when the text embedding carries
    Compel token weights. embeddings = (unconditional, text).

    eps_hat = eps_text + s (eps_text - eps_uncond), the authors' form (standard CFG at s + 1);
    direction = eps_hat - noise.
    """

    def direction(self, eps, noise, progress):
        eps_uncond, eps_text = eps
        return eps_text + self.cfg_scale * (eps_text - eps_uncond) - noise


class CSD(ScoreDistillation):
    """Classifier score distillation (Yu et al. 2023) with a negative prompt.
    embeddings = (negative, empty, text).

    direction = s (eps_text - eps_ref), eps_ref moving linearly over the run from eps_neg
    (progress 0) to (eps_neg + eps_empty) / 2 (progress 1): the negative prompt pushes hard
    early and is softened by the plain classifier score later.
    """

    def direction(self, eps, noise, progress):
        eps_neg, eps_empty, eps_text = eps
        eps_ref = eps_neg + progress * ((eps_neg + eps_empty) / 2 - eps_neg)
        return self.cfg_scale * (eps_text - eps_ref)


def make_guidance(name: str, components: DiffusionComponents, prompt: str,
                  cfg_scale: float = 100.0, use_template: bool = True,
                  negative_prompt: str = NEGATIVE_PROMPT) -> ScoreDistillation:
    """The loss term for guidance ``name`` (one of GUIDANCE_NAMES), its embeddings computed now.

    se-sds: SDS on the Compel-weighted templated prompt, the plain negative prompt as the
            unconditional (Text2VDM). sds: the same without weighting. csd: see CSD.
    ``prompt`` carries weighting syntax only for se-sds; the plain guidances refuse it.
    ``cfg_scale`` in (0, MAX_CFG_SCALE]; it runs on the components' device and dtype.
    """
    prompts.check_inputs(name, prompt, cfg_scale, negative_prompt)
    prediction = components.scheduler.config.prediction_type
    if prediction != "epsilon":
        raise InputError(Words(bare("model"), f": expected an epsilon-prediction model such as {DEFAULT_MODEL}, "
                               f"got {prediction!r}"))
    tokenizer, text = components.tokenizer, prompts.apply_template(prompt, use_template)
    prompts.check_length(tokenizer, [negative_prompt], "negative_prompt", negative_prompt, False)
    if name == "se-sds":
        pieces = [fragment for fragment, _ in prompts.weighted_fragments(text)]
    else:
        pieces = [text]
    prompts.check_length(tokenizer, pieces, "prompt", prompt, use_template)

    negative = prompts.encode_plain(components, negative_prompt)
    if name == "se-sds":
        return SDS(components, torch.cat([negative, prompts.encode_weighted(components, text)]),
                   cfg_scale)
    conditional = prompts.encode_plain(components, text)
    if name == "sds":
        return SDS(components, torch.cat([negative, conditional]), cfg_scale)
    empty = prompts.encode_plain(components, "")
    return CSD(components, torch.cat([negative, empty, conditional]), cfg_scale)
