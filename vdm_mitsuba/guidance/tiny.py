"""Tiny, randomly initialised Stable-Diffusion-shaped components for tests and dry runs.

The shapes follow SD 2.1-base where it matters to the guidance code: 4 latent channels, VAE
downsampling factor 8 (so a 64 px render gives 8x8 latents), a CLIP text encoder with a
77-token context, a byte-level BPE CLIP tokenizer and SD 2.1's noise schedule (epsilon
prediction, scaled_linear betas 0.00085..0.012, 1000 steps). Everything else is as small as
the diffusers classes allow, so a whole SDS step runs in well under a second on a CPU.
"""
from collections import Counter

import torch
from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel
from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer
from transformers.convert_slow_tokenizer import bytes_to_unicode

from .models import DiffusionComponents

MAX_TOKENS = 77         # SD's text context: bos + 75 prompt tokens + eos
RESOLUTION = 64         # pixels the tiny model takes (latents 8x8)
_HIDDEN = 32            # text-embedding width = UNet cross-attention width

# Words the tiny tokenizer learns as whole tokens: the authors' template and negative prompt
# and the prompts used in tests. Any other text still tokenizes through the byte alphabet.
_CORPUS = (
    "a DSLR normal map of a {}, 3d model, best quality, high quality, extremely detailed, "
    "good geometry worst quality, low quality, bad geometry dragon horn horns ear ears spike "
    "spikes scales brick wall wing wings cat cute sharp pointy"
)


def _learn_bpe(words: list[str]) -> list[tuple[str, str]]:
    """Byte-pair merges learnt greedily until every corpus word is one token.

    CLIP's BPE marks the last symbol of a word with "</w>"; ties in pair frequency are broken
    by the pair itself so the merges (and hence token ids) never depend on hash order.
    """
    encoder = bytes_to_unicode()
    counts = Counter("".join(encoder[b] for b in w.encode()) for w in words)
    split = {w: list(w[:-1]) + [w[-1] + "</w>"] for w in counts}
    merges = []
    while True:
        pairs = Counter()
        for w, symbols in split.items():
            for pair in zip(symbols, symbols[1:], strict=False):  # neighbours
                pairs[pair] += counts[w]
        if not pairs:
            return merges
        best = min(pairs, key=lambda p: (-pairs[p], p))
        merges.append(best)
        for w, symbols in split.items():
            merged, i = [], 0
            while i < len(symbols):
                if i + 1 < len(symbols) and (symbols[i], symbols[i + 1]) == best:
                    merged.append(symbols[i] + symbols[i + 1])
                    i += 2
                else:
                    merged.append(symbols[i])
                    i += 1
            split[w] = merged


def tiny_vocab() -> tuple[dict[str, int], list[tuple[str, str]]]:
    """The tiny tokenizer's vocabulary and merges, in CLIP's layout: 256 byte symbols, each
    again with "</w>", the merges learnt from ``_CORPUS``, then <|startoftext|>, <|endoftext|>."""
    alphabet = list(bytes_to_unicode().values())
    words = _CORPUS.lower().replace(",", " ").replace("{}", " ").split()
    merges = _learn_bpe(words)
    tokens = alphabet + [s + "</w>" for s in alphabet] + ["".join(m) for m in merges]
    tokens += ["<|startoftext|>", "<|endoftext|>"]
    return {t: i for i, t in enumerate(dict.fromkeys(tokens))}, merges


def tiny_tokenizer() -> CLIPTokenizer:
    """A CLIP byte-level BPE tokenizer over ``tiny_vocab()``; pads with <|endoftext|> (the
    CLIPTokenizer default) and takes at most MAX_TOKENS tokens, bos and eos included."""
    vocab, merges = tiny_vocab()
    return CLIPTokenizer(vocab=vocab, merges=merges, model_max_length=MAX_TOKENS)


def tiny_components(seed: int = 0) -> DiffusionComponents:
    """Seeded random tiny components (float32, CPU); the global torch RNG is left untouched."""
    tokenizer = tiny_tokenizer()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        text_encoder = CLIPTextModel(CLIPTextConfig(
            vocab_size=len(tokenizer), hidden_size=_HIDDEN, intermediate_size=64,
            num_hidden_layers=2, num_attention_heads=4, max_position_embeddings=MAX_TOKENS,
            bos_token_id=tokenizer.bos_token_id, eos_token_id=tokenizer.eos_token_id,
            pad_token_id=tokenizer.pad_token_id, projection_dim=_HIDDEN))
        vae = AutoencoderKL(
            down_block_types=("DownEncoderBlock2D",) * 4, up_block_types=("UpDecoderBlock2D",) * 4,
            block_out_channels=(8, 8, 16, 16), layers_per_block=1, norm_num_groups=4,
            latent_channels=4, sample_size=RESOLUTION, scaling_factor=0.18215)
        unet = UNet2DConditionModel(
            sample_size=RESOLUTION // 8, in_channels=4, out_channels=4, layers_per_block=1,
            block_out_channels=(16, 32), norm_num_groups=8, cross_attention_dim=_HIDDEN,
            down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"),
            up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
            attention_head_dim=2, use_linear_projection=True)
    scheduler = DDPMScheduler(
        num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012,
        beta_schedule="scaled_linear", prediction_type="epsilon", clip_sample=False,
        steps_offset=1)
    for module in (text_encoder, vae, unet):
        module.eval().requires_grad_(False)
    return DiffusionComponents(unet=unet, vae=vae, text_encoder=text_encoder,
                               tokenizer=tokenizer, scheduler=scheduler)
