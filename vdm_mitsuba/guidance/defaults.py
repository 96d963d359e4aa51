"""The guidance's constants: the authors' model, prompt template and negative prompt, and the choices."""

DEFAULT_MODEL = "stabilityai/stable-diffusion-2-1-base"  # the model the authors use
# Text2VDM's release wraps every prompt like this; the negative prompt is its unconditional.
TEMPLATE = ("a DSLR normal map of a {prompt}, 3d model, best quality, high quality, "
            "extremely detailed, good geometry")
NEGATIVE_PROMPT = "worst quality, low quality, bad geometry"
GUIDANCE_NAMES = ("se-sds", "sds", "csd")
# The UNet's and VAE's number format. fp32, as the authors' release runs them (sd.py loads the
# model without a dtype): with CFG 100 the difference of two noise predictions is amplified a
# hundredfold, and the VAE's backward has no loss scaling. bf16 about halves the CPU's guidance
# time (measured) and fp16 CUDA's, at coarser noise predictions and a risk of non-finite steps.
PRECISIONS = ("fp32", "bf16", "fp16")
