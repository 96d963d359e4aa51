"""Write a tiny random Stable-Diffusion-shaped model as a diffusers folder.

    python scripts/make_tiny_model.py OUT_DIR [--seed S]

OUT_DIR gets unet/, vae/, text_encoder/, tokenizer/ (CLIP's vocab.json + merges.txt layout,
as in SD 2.1-base) and scheduler/, plus model_index.json, so ``--model OUT_DIR`` loads it
through the same loader as the real model. The weights are ``tiny_components(seed)``'s: random,
for wiring checks and dry runs, not for brushes. It takes 64 px renders (8x8 latents).
"""
import argparse
import json
import sys
from pathlib import Path

import diffusers

# Writes the tiny model's parts, which only the guidance package knows how to build.
from vdm_mitsuba.guidance.tiny import MAX_TOKENS, tiny_components, tiny_vocab


def write_tokenizer(folder: Path, tokenizer) -> None:
    """The tokenizer as the files a CLIPTokenizer reads: vocab.json, merges.txt, config."""
    folder.mkdir(parents=True)
    vocab, merges = tiny_vocab()
    (folder / "vocab.json").write_text(json.dumps(vocab, ensure_ascii=False), encoding="utf-8")
    (folder / "merges.txt").write_text(
        "#version: 0.2\n" + "".join(f"{a} {b}\n" for a, b in merges), encoding="utf-8")
    config = {"tokenizer_class": "CLIPTokenizer", "model_max_length": MAX_TOKENS,
              "bos_token": tokenizer.bos_token, "eos_token": tokenizer.eos_token,
              "pad_token": tokenizer.pad_token, "unk_token": tokenizer.unk_token}
    (folder / "tokenizer_config.json").write_text(json.dumps(config, indent=2), encoding="utf-8")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.out_dir.exists() and any(args.out_dir.iterdir()):
        parser.error(f"OUT_DIR {args.out_dir}: expected a new or empty folder")
    parts = tiny_components(args.seed)
    for name in ("unet", "vae", "text_encoder", "scheduler"):
        getattr(parts, name).save_pretrained(args.out_dir / name)
    write_tokenizer(args.out_dir / "tokenizer", parts.tokenizer)
    index = {"_class_name": "StableDiffusionPipeline", "_diffusers_version": diffusers.__version__,
             "unet": ["diffusers", "UNet2DConditionModel"], "vae": ["diffusers", "AutoencoderKL"],
             "text_encoder": ["transformers", "CLIPTextModel"],
             "tokenizer": ["transformers", "CLIPTokenizer"],
             "scheduler": ["diffusers", type(parts.scheduler).__name__],
             "safety_checker": [None, None], "feature_extractor": [None, None],
             "requires_safety_checker": False}
    (args.out_dir / "model_index.json").write_text(json.dumps(index, indent=2))
    print(args.out_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
