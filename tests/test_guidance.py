"""Guidance: SDS / SE-SDS / CSD on tiny seeded diffusers components, checked against the
formulas recomputed independently (separate UNet passes, hand-built embeddings)."""
import dataclasses
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from diffusers import DDPMScheduler

from vdm_mitsuba.config import GuidanceConfig
from vdm_mitsuba.diffusion import DEFAULT_MODEL, NEGATIVE_PROMPT, TEMPLATE
from vdm_mitsuba.errors import InputError
from vdm_mitsuba.guidance import (
    distillation_loss,
    load_components,
    make_guidance,
    model_dtype,
    sample_timestep,
    timestep_bounds,
    tiny_components,
)
from vdm_mitsuba.guidance.prompts import encode_weighted
from vdm_mitsuba.step import Step

REPO = Path(__file__).resolve().parents[1]
SEED = 7




@pytest.fixture(scope="module")
def parts():
    return tiny_components(seed=0)


def embed(parts, text):
    """Reference plain embedding: pad to the context with the tokenizer, last hidden states."""
    ids = parts.tokenizer(text, padding="max_length", max_length=parts.tokenizer.model_max_length,
                          return_tensors="pt").input_ids
    with torch.no_grad():
        return parts.text_encoder(ids).last_hidden_state


def reference_eps(parts, latents, embeddings, seed, progress):
    """Replays the generator (timestep, then noise) and runs the UNet once per embedding."""
    generator = torch.Generator().manual_seed(seed)
    low, high = timestep_bounds(progress)
    t = int(torch.randint(int(1000 * low), int(1000 * high) + 1, (1,), generator=generator))
    noise = torch.randn(latents.shape, generator=generator)
    alpha_bar = parts.scheduler.alphas_cumprod[t]
    noisy = alpha_bar.sqrt() * latents + (1 - alpha_bar).sqrt() * noise
    with torch.no_grad():
        eps = [parts.unet(noisy, t, encoder_hidden_states=e.expand(len(latents), -1, -1)).sample
               for e in embeddings]
    return t, noise, 1 - alpha_bar, eps


def sample_latents():
    return torch.randn(2, 4, 8, 8, generator=torch.Generator().manual_seed(1))


def assert_close_scaled(actual, expected):
    torch.testing.assert_close(actual, expected, rtol=1e-4, atol=1e-5 * expected.abs().max().item())


# --- timestep schedule -------------------------------------------------------------------

@pytest.mark.parametrize("progress", [0.0, 0.1, 0.25, 0.5, 0.81, 1.0])
def test_timestep_bounds_follow_the_sqrt_annealing(progress):
    low, high = timestep_bounds(progress)
    assert low == pytest.approx(0.3 - (0.3 - 0.2) * math.sqrt(progress))
    assert high == pytest.approx(0.98 - (0.98 - 0.5) * math.sqrt(progress))


def test_timestep_bounds_endpoints_and_sampled_range():
    assert timestep_bounds(0.0) == pytest.approx((0.3, 0.98))
    assert timestep_bounds(1.0) == pytest.approx((0.2, 0.5))
    generator = torch.Generator().manual_seed(0)
    drawn = {sample_timestep(1.0, 1000, generator) for _ in range(3000)}
    assert min(drawn) == 200 and max(drawn) == 500
    again = [sample_timestep(0.4, 1000, torch.Generator().manual_seed(3)) for _ in range(2)]
    assert again[0] == again[1]


# --- the gradient on the latents -----------------------------------------------------------

@pytest.mark.parametrize("progress", [0.0, 0.6])
def test_sds_gradient_is_weighted_cfg_residual(parts, progress):
    prompt = "a dragon horn"
    guidance = make_guidance("sds", parts, prompt, cfg_scale=100.0)
    latents = sample_latents()
    grad, t = guidance.latent_grad(latents, torch.Generator().manual_seed(SEED), progress)

    embeddings = [embed(parts, NEGATIVE_PROMPT), embed(parts, TEMPLATE.format(prompt=prompt))]
    t_ref, noise, w, (eps_uncond, eps_text) = reference_eps(parts, latents, embeddings, SEED,
                                                            progress)
    eps_hat = eps_text + 100.0 * (eps_text - eps_uncond)
    assert t == t_ref
    assert grad.shape == latents.shape and torch.isfinite(grad).all()
    assert_close_scaled(grad, w * (eps_hat - noise))


@pytest.mark.parametrize("progress", [0.0, 0.5, 1.0])
def test_csd_gradient_anneals_from_negative_to_mean_of_negative_and_empty(parts, progress):
    prompt = "a dragon horn"
    guidance = make_guidance("csd", parts, prompt, cfg_scale=40.0)
    latents = sample_latents()
    grad, _ = guidance.latent_grad(latents, torch.Generator().manual_seed(SEED), progress)

    embeddings = [embed(parts, NEGATIVE_PROMPT), embed(parts, ""),
                  embed(parts, TEMPLATE.format(prompt=prompt))]
    _, _, w, (eps_neg, eps_empty, eps_text) = reference_eps(parts, latents, embeddings, SEED,
                                                            progress)
    eps_ref = (1 - progress / 2) * eps_neg + (progress / 2) * eps_empty
    assert_close_scaled(grad, w * 40.0 * (eps_text - eps_ref))


def test_distillation_loss_gradient_is_grad():
    generator = torch.Generator().manual_seed(0)
    latents = torch.randn(3, 4, 8, 8, generator=generator, requires_grad=True)
    grad = torch.randn(3, 4, 8, 8, generator=generator)
    distillation_loss(latents, grad).backward()
    torch.testing.assert_close(latents.grad, grad)


def test_encode_resizes_and_samples_the_vae_posterior(parts):
    guidance = make_guidance("sds", parts, "a dragon horn")
    normals = torch.rand(2, 128, 128, 3, generator=torch.Generator().manual_seed(2))
    latents = guidance.encode(normals, torch.Generator().manual_seed(SEED))

    images = torch.nn.functional.interpolate(normals.permute(0, 3, 1, 2), size=(64, 64),
                                             mode="bilinear", align_corners=False)
    with torch.no_grad():
        posterior = parts.vae.encode(images * 2 - 1).latent_dist
    eps = torch.randn(posterior.mean.shape, generator=torch.Generator().manual_seed(SEED))
    assert latents.shape == (2, 4, 8, 8)
    torch.testing.assert_close(latents, (posterior.mean + posterior.std * eps) * 0.18215)


@pytest.mark.parametrize("name", ["se-sds", "csd"])
def test_loss_term_backpropagates_the_latent_gradient_to_the_normals(parts, name):
    guidance = make_guidance(name, parts, "a dragon horn++" if name == "se-sds" else "a horn")
    normals = torch.rand(2, 64, 64, 3, generator=torch.Generator().manual_seed(4),
                         requires_grad=True)
    step = Step(iteration=300, iterations=1000, vertices=None, rendered=normals, cameras=[],
                generator=torch.Generator().manual_seed(SEED))
    loss = guidance(step)
    assert loss.shape == () and torch.isfinite(loss)
    loss.backward()
    assert torch.isfinite(normals.grad).all() and normals.grad.abs().max() > 0

    # Same draws by hand: posterior sample, timestep, noise; then the VAE's vector-Jacobian.
    generator = torch.Generator().manual_seed(SEED)
    probe = normals.detach().requires_grad_()
    latents = guidance.encode(probe, generator)
    grad, _ = guidance.latent_grad(latents.detach(), generator, step.progress)
    (expected,) = torch.autograd.grad(latents, probe, grad)
    assert_close_scaled(normals.grad, expected)


def test_fp16_model_takes_and_returns_float32(parts):
    fresh = tiny_components(0)
    half = dataclasses.replace(parts, unet=fresh.unet.half(), vae=fresh.vae.half())
    guidance = make_guidance("se-sds", half, "a dragon horn++")
    normals = torch.rand(2, 64, 64, 3, requires_grad=True)
    loss = guidance(Step(iteration=0, iterations=10, vertices=None, rendered=normals,
                         generator=torch.Generator().manual_seed(SEED)))
    loss.backward()
    assert loss.dtype == torch.float32 and normals.grad.dtype == torch.float32
    assert torch.isfinite(normals.grad).all() and normals.grad.abs().max() > 0


def test_bf16_model_gives_nearly_the_fp32_gradient(parts):
    """--precision bf16 (the CPU's fast path): same draws, a float32 gradient pointing the same way."""
    grads = []
    for dtype in (torch.float32, torch.bfloat16):
        fresh = tiny_components(0)
        guidance = make_guidance("se-sds", dataclasses.replace(parts, unet=fresh.unet.to(dtype),
                                                               vae=fresh.vae.to(dtype)),
                                 "a dragon horn++")
        normals = torch.rand(2, 64, 64, 3, generator=torch.Generator().manual_seed(1)).requires_grad_()
        guidance(Step(iteration=0, iterations=10, vertices=None, rendered=normals,
                      generator=torch.Generator().manual_seed(SEED))).backward()
        grads.append(normals.grad.ravel())
    assert grads[1].dtype == torch.float32 and torch.isfinite(grads[1]).all()
    assert torch.nn.functional.cosine_similarity(*grads, dim=0) > 0.98
    assert not torch.equal(*grads), "bf16 really ran"


# --- embeddings: template, Compel weighting ----------------------------------------------

def token_positions(parts, text, word):
    ids = parts.tokenizer(text).input_ids
    target = parts.tokenizer.convert_tokens_to_ids(word + "</w>")
    return [i for i, token in enumerate(ids) if token == target]


@pytest.mark.parametrize("prompt, plain, words, scale", [
    ("a dragon horn++", "a dragon horn", ["horn"], 1.1 ** 2),
    ("a dragon horn+", "a dragon horn", ["horn"], 1.1),
    ("a (dragon horn)1.3", "a dragon horn", ["dragon", "horn"], 1.3),
])
def test_compel_upweighting_scales_only_the_weighted_tokens_from_the_empty_prompt(
        parts, prompt, plain, words, scale):
    weighted = encode_weighted(parts, prompt)
    e, e0 = embed(parts, plain), embed(parts, "")
    positions = [i for w in words for i in token_positions(parts, plain, w)]
    assert len(positions) == len(words)
    expected = e.clone()
    expected[:, positions] = e0[:, positions] + scale * (e[:, positions] - e0[:, positions])
    torch.testing.assert_close(weighted, expected)
    others = [i for i in range(e.shape[1]) if i not in positions]
    assert torch.equal(weighted[:, others], e[:, others])


def test_guidance_embeddings_are_template_weighted_and_negative(parts):
    prompt = "a dragon horn++"
    se_sds = make_guidance("se-sds", parts, prompt)
    text = TEMPLATE.format(prompt=prompt)
    torch.testing.assert_close(se_sds.embeddings[0:1], embed(parts, NEGATIVE_PROMPT))
    torch.testing.assert_close(se_sds.embeddings[1:2], encode_weighted(parts, text))
    # Without weights Compel's embedding is the plain pipeline embedding.
    unweighted = make_guidance("se-sds", parts, "a dragon horn").embeddings
    torch.testing.assert_close(unweighted, make_guidance("sds", parts, "a dragon horn").embeddings)
    bare = make_guidance("sds", parts, "a dragon horn", use_template=False, negative_prompt="")
    torch.testing.assert_close(bare.embeddings, torch.cat([embed(parts, ""),
                                                           embed(parts, "a dragon horn")]))


def test_tiny_tokenizer_covers_any_text_within_77_tokens(parts):
    tokenizer = parts.tokenizer
    assert tokenizer.model_max_length == 77
    ids = tokenizer("a zebra-striped horn ☃ 3d").input_ids
    assert ids[0] == tokenizer.bos_token_id and ids[-1] == tokenizer.eos_token_id
    assert tokenizer.unk_token_id not in ids[1:-1]
    assert tokenizer.decode(ids, skip_special_tokens=True) == "a zebra - striped horn ☃ 3 d"  # CLIP splits digits
    assert len(tokenizer(TEMPLATE.format(prompt="dragon horn")).input_ids) < 30


# --- loading -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("model") / "tiny"
    subprocess.run([sys.executable, str(REPO / "scripts" / "make_tiny_model.py"), str(folder),
                    "--seed", "3"], check=True, cwd=REPO, capture_output=True)
    return folder


def test_make_tiny_model_folder_loads_through_the_loader(tiny_folder):
    loaded, built = load_components(str(tiny_folder)), tiny_components(seed=3)
    for name in ("unet", "vae", "text_encoder"):
        a, b = getattr(loaded, name).state_dict(), getattr(built, name).state_dict()
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
        assert not getattr(loaded, name).training
    text = "a DSLR normal map of a zebra horn++ ☃"
    assert loaded.tokenizer(text).input_ids == built.tokenizer(text).input_ids
    assert loaded.tokenizer.model_max_length == 77
    assert torch.equal(loaded.scheduler.alphas_cumprod, built.scheduler.alphas_cumprod)
    assert loaded.scheduler.config.prediction_type == "epsilon"
    half = load_components(str(tiny_folder), dtype=torch.float16)
    assert half.unet.dtype == half.vae.dtype == torch.float16
    assert half.text_encoder.dtype == torch.float32
    assert load_components(str(tiny_folder), dtype=model_dtype("bf16")).unet.dtype == torch.bfloat16
    assert model_dtype(GuidanceConfig(prompt="a horn").precision) == torch.float32, "the release's fp32"


@pytest.mark.parametrize("component", ["unet", "vae", "text_encoder", "tokenizer", "scheduler"])
def test_missing_component_is_named(tiny_folder, tmp_path, component):
    folder = tmp_path / "model"
    shutil.copytree(tiny_folder, folder)
    shutil.rmtree(folder / component)
    with pytest.raises(InputError, match=f"lacks {component}/"):
        load_components(str(folder))


def test_missing_weights_are_named(tiny_folder, tmp_path):
    folder = tmp_path / "model"
    shutil.copytree(tiny_folder, folder)
    (folder / "vae" / "diffusion_pytorch_model.safetensors").unlink()
    with pytest.raises(InputError, match="cannot load vae"):
        load_components(str(folder))


def test_uncached_hub_model_fails_fast_with_instructions():
    # A fresh interpreter, offline as the tests must be (online, the loader makes one short try).
    env = dict(os.environ, HF_HUB_OFFLINE="1")
    code = ("import time; from vdm_mitsuba.guidance import load_components\n"
            "from vdm_mitsuba.errors import InputError\n"
            "start = time.time()\n"
            "try: load_components('vdm-mitsuba-tests/not-cached')\n"
            "except InputError as e: print(round(time.time() - start, 2)); print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True,
                         text=True, timeout=60).stdout.splitlines()
    assert float(out[0]) < 10  # no wait for the network (the hub's timeout is 10 s a try)
    assert "not in the local Hugging Face cache" in out[1]
    assert "hf download vdm-mitsuba-tests/not-cached --local-dir DIR" in out[1]
    assert out[1].startswith("model vdm-mitsuba-tests/not-cached: ") and out[1].endswith("pass model='DIR'")


def test_prompts_import_compel_without_notices_and_leave_the_verbosity_as_it_was():
    """compel imports diffusers' pipelines, whose image processors announce a missing torchvision:
    an API user parsing a prompt reads nothing of it, at transformers' verbosity of their choice.
    Reading a prompt loads Compel's parser alone (no torch, no diffusers); the compel imported
    after it, to encode, takes that parser as its own."""
    env = {k: v for k, v in os.environ.items() if k != "TRANSFORMERS_VERBOSITY"}
    code = ("import sys\n"
            "import transformers.utils.logging as logging; logging.set_verbosity_info()\n"
            "from vdm_mitsuba.guidance.prompts import compel_package, prompt_parser, weighted_fragments\n"
            "print(weighted_fragments('a horn++'), logging.get_verbosity(), 'torch' in sys.modules, "
            "'diffusers' in sys.modules)\n"
            "print(compel_package().prompt_parser is prompt_parser(), logging.get_verbosity())\n")
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert (done.stdout, done.stderr) == ("[('a', 1.0), ('horn', 1.2100000000000002)] 20 False False\nTrue 20\n", "")


def test_path_that_is_neither_folder_nor_hub_id(tiny_folder):
    with pytest.raises(InputError, match="expected a diffusers folder or a hub id, got a file"):
        load_components(str(tiny_folder / "model_index.json"))
    with pytest.raises(InputError, match="no such folder"):
        load_components("./no/such/folder")


# --- bad input -----------------------------------------------------------------------------

def refuses(match, *args, **kwargs):
    with pytest.raises(InputError, match=match) as caught:
        make_guidance(*args, **kwargs)
    assert "\n" not in str(caught.value)
    return str(caught.value)


@pytest.mark.parametrize("prompt", ["", "   "])
def test_empty_prompt(parts, prompt):
    refuses("^prompt .*non-empty", "se-sds", parts, prompt)


@pytest.mark.parametrize("prompt, problem", [
    ("a (dragon horn", "a '\\(' without its '\\)'"),
    ("a dragon horn)", "a '\\)' without its '\\('"),
    ("a (dragon horn)x1.3", "expected a weight .*'x1.3'"),
    ("a (dragon horn)1.3.5", "expected a weight .*'1.3.5'"),
    ("a (dragon horn:1.3)", "write \\(words\\)1.3"),
    ('a "dragon horn', "double quotes"),
    ("a horn+-", "mixes"),
    ("(a, b).blend(1, 1)", "operators are not supported"),
])
def test_malformed_weighting(parts, prompt, problem):
    refuses(f"^prompt .*{problem}", "se-sds", parts, prompt)


def test_weighting_needs_se_sds(parts):
    assert refuses("needs", "sds", parts, "a dragon horn++") == (
        "prompt 'a dragon horn++': weighting syntax (word+, (words)1.3) needs guidance='se-sds', sds takes plain text")
    refuses("needs guidance='se-sds', csd takes", "csd", parts, "a (dragon horn)1.3")
    refuses("^negative_prompt = 'bad\\+': expected plain text", "se-sds", parts, "a horn", negative_prompt="bad+")


@pytest.mark.parametrize("name, word", [("se-sds", "horn++"), ("sds", "horn"), ("csd", "horn")])
def test_prompt_over_the_token_limit(parts, name, word):
    prompt = " ".join([word] * 60)
    count = len(parts.tokenizer(TEMPLATE.format(prompt=" ".join(["horn"] * 60))).input_ids)
    refuses(f"{count} tokens with the template, {count - 77} over the text encoder's limit of 77",
            name, parts, prompt)
    make_guidance(name, parts, prompt, use_template=False)  # fits without the template


@pytest.mark.parametrize("scale", [0, -1.0, 1000.5, float("nan"), float("inf"), "100"])
def test_cfg_scale_out_of_range(parts, scale):
    refuses("^cfg_scale = .*: expected a number in \\(0, 1000\\]", "sds", parts, "a horn", cfg_scale=scale)


def test_unknown_guidance_and_v_prediction_model(parts):
    refuses("^guidance = 'vsd': expected one of se-sds, sds, csd", "vsd", parts, "a horn")
    v_model = dataclasses.replace(parts, scheduler=DDPMScheduler(prediction_type="v_prediction"))
    assert refuses("epsilon-prediction", "sds", v_model, "a horn") == (
        f"model: expected an epsilon-prediction model such as {DEFAULT_MODEL}, got 'v_prediction'")


# --- the real model, where it is available -------------------------------------------------

@pytest.mark.slow
def test_stable_diffusion_2_1_base_step():
    """One SE-SDS step with the real weights (VDM_MITSUBA_MODEL, else the default hub id in the
    local cache); skipped where they are absent. A GPU check: minutes on a CPU."""
    device = "cuda" if torch.cuda.is_available() else "cpu"
    dtype = torch.float16 if device == "cuda" else torch.float32
    try:
        parts = load_components(os.environ.get("VDM_MITSUBA_MODEL", DEFAULT_MODEL), device, dtype)
    except InputError as error:
        pytest.skip(str(error))
    guidance = make_guidance("se-sds", parts, "a dragon horn++")
    assert guidance.resolution == 512 and guidance.embeddings.shape == (2, 77, 1024)
    normals = torch.full((1, 256, 256, 3), 0.5, requires_grad=True)
    loss = guidance(Step(iteration=0, iterations=10, vertices=None, rendered=normals,
                         generator=torch.Generator().manual_seed(SEED)))
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(normals.grad).all()
    assert normals.grad.abs().max() > 0


def test_vae_checkpointing_changes_no_bit_of_the_gradient(parts):
    """The encoder recomputed in backward, view by view (to save memory), gives exactly the kept graph's gradient."""
    guidance = make_guidance("se-sds", parts, "a horn++")
    assert guidance.vae.is_gradient_checkpointing

    def normals_grad():
        normals = torch.rand(2, 64, 64, 3, generator=torch.Generator().manual_seed(3)).requires_grad_(True)
        guidance(Step(iteration=0, iterations=10, vertices=None, rendered=normals,
                      generator=torch.Generator().manual_seed(SEED))).backward()
        return normals.grad

    checkpointed = normals_grad()
    guidance.vae.disable_gradient_checkpointing()
    try:
        kept = normals_grad()
    finally:
        guidance.vae.enable_gradient_checkpointing()
    assert checkpointed.abs().max() > 0 and torch.equal(checkpointed, kept)
