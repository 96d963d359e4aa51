"""CLIP for the geometry CLIP score: load it from a folder or the Hugging Face cache, or make a tiny one.

The paper does not name its CLIP; ``DEFAULT_CLIP`` is OpenAI's ViT-B/32, the usual choice for
text-to-3D CLIP scores. Like vdm_mitsuba.guidance.models, a hub id is looked up in the local
cache first and downloaded with one short try only when HF_HUB_OFFLINE is not set, so a missing
model fails in seconds with instructions.
"""
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError
from .hub import quiet_loading, resolve_model
from .wording import Words, hint, named

DEFAULT_CLIP = "openai/clip-vit-base-patch32"
# The PyTorch weights and the processor's files; the hub repo also holds TF and Flax copies.
HUB_FILES = ["*.json", "*.txt", "model.safetensors"]
TINY_IMAGE = 32  # pixels the tiny CLIP's vision tower takes


@dataclass(frozen=True)
class Clip:
    """A transformers CLIPModel (eval, frozen) and the CLIPProcessor that prepares its inputs."""

    model: object
    processor: object
    name: str

    def check_text(self, text: str, name: str = "prompt") -> None:
        """Refuse a text longer than the text tower's context (CLIP would silently cut it)."""
        tokenizer = self.processor.tokenizer
        count = len(tokenizer(text).input_ids)
        if count > tokenizer.model_max_length:
            raise InputError(Words(named(name, text, repr(text)), f": {count} CLIP tokens, over {self.name}'s "
                                   f"limit of {tokenizer.model_max_length}"))


def _resolve(model: str) -> Path:
    return resolve_model(model, "clip", HUB_FILES, "a CLIP folder (config.json, processor files)",
                         Words("; or leave the CLIP score out with ", hint("clip", None)))


def load_clip(model: str = DEFAULT_CLIP, device: str = "cpu") -> Clip:
    """CLIPModel and CLIPProcessor from a folder or the local cache copy of a hub id."""
    folder = _resolve(model)
    if not (folder / "config.json").is_file():
        raise InputError(Words(named("clip", model), f": {folder} has no config.json; expected a transformers "
                               "CLIP folder"))
    quiet_loading()
    from transformers import CLIPModel, CLIPProcessor

    try:
        processor = CLIPProcessor.from_pretrained(folder)
        clip = CLIPModel.from_pretrained(folder)
    except (OSError, ValueError, TypeError) as error:
        raise InputError(Words(named("clip", model), f": cannot load a CLIP model from {folder}: "
                               f"{str(error).splitlines()[0]}")) from None
    return Clip(clip.to(device).eval().requires_grad_(False), processor, model)


def tiny_clip(seed: int = 0) -> Clip:
    """A seeded random CLIP a few layers deep (float32, CPU) for tests and dry runs.

    It reads 32 px images and uses the tiny diffusion model's CLIP tokenizer; its scores mean
    nothing, they only exercise the code path. The global torch RNG is left untouched.
    """
    quiet_loading()  # first: importing the image processor is what warns
    import torch
    from transformers import CLIPConfig, CLIPImageProcessor, CLIPModel, CLIPProcessor

    from .guidance.tiny import MAX_TOKENS, tiny_tokenizer

    tokenizer = tiny_tokenizer()
    text = dict(vocab_size=len(tokenizer), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                num_attention_heads=4, max_position_embeddings=MAX_TOKENS, bos_token_id=tokenizer.bos_token_id,
                eos_token_id=tokenizer.eos_token_id, pad_token_id=tokenizer.pad_token_id)
    vision = dict(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=4,
                  image_size=TINY_IMAGE, patch_size=8)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = CLIPModel(CLIPConfig(text_config=text, vision_config=vision, projection_dim=16))
    images = CLIPImageProcessor(size={"shortest_edge": TINY_IMAGE},
                                crop_size={"height": TINY_IMAGE, "width": TINY_IMAGE})
    return Clip(model.eval().requires_grad_(False), CLIPProcessor(image_processor=images, tokenizer=tokenizer),
                f"tiny-clip-{seed}")


def cached_clip(model: str, device: str, cache: dict):
    """The CLIP model ``model`` (a hub id in the local cache, or a folder) on ``device`` for
    ``Brush.evaluate(clip=...)``, loaded once and kept in ``cache`` (the studio's) like a guide.
    A model that does not load raises InputError and is tried again at the next call."""
    from .backend import check_device

    key = (model, device)
    if key not in cache:
        check_device(device)
        cache[key] = load_clip(model, device)
    return cache[key]
