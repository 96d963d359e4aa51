"""The guidance's constants: the authors' model, prompt template and negative prompt, and the choices."""

DEFAULT_MODEL = "stabilityai/stable-diffusion-2-1-base"  # the model the authors use
# Text2VDM's release wraps every prompt like this; the negative prompt is its unconditional.
TEMPLATE = ("a DSLR normal map of a {prompt}, 3d model, best quality, high quality, "
            "extremely detailed, good geometry")
NEGATIVE_PROMPT = "worst quality, low quality, bad geometry"
GUIDANCE_NAMES = ("se-sds", "sds", "csd")
# The UNet's and VAE's number format. auto: fp16 on CUDA (as the authors run), fp32 on the CPU;
# bf16 about halves the CPU's guidance time (measured), at coarser noise predictions.
PRECISIONS = ("auto", "fp32", "bf16", "fp16")
