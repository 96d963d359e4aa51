"""Prompts to text embeddings: the authors' template, Compel token weighting, checks.

Weighting syntax (Compel's, as the Text2VDM release uses it): ``horn+`` weighs "horn" by 1.1,
``horn++`` by 1.1^2, ``horn-`` by 0.9, ``(dragon horn)1.3`` by 1.3. Only ``se-sds`` reads it;
the plain guidances refuse it rather than silently drop it.

Compel parses almost anything without complaint (``(horn`` becomes the literal text "(horn",
``(horn)x1`` becomes "horn x1", A1111's ``(horn:1.3)`` becomes "horn:1 . 3" at weight 1), so
``check_syntax`` checks it first and names what it expected. ``flag`` in the checks is the
keyword an error names first (``prompt``, ``negative_prompt``), which each door names its own way.

Reading and checking a prompt needs no model, nor torch: Compel's parser alone is loaded for it
(``prompt_parser``), so a check (``check_inputs``, the add-on's weights line) answers in about a
second; the encoders import torch and the whole of Compel where they run.
"""
import functools
import importlib
import importlib.util
import re
import sys
from pathlib import Path

from ..diffusion import GUIDANCE_NAMES, MAX_CFG_SCALE, NEGATIVE_PROMPT, TEMPLATE
from ..errors import InputError
from ..wording import Words, hint, named

_OPERATORS = re.compile(r"\.(blend|and|add|swap|attend)\(|\b(with|use)Lora\(")
_ESCAPED = re.compile(r"\\[()\"]")
# What may follow a ')' directly: nothing or a weight (a number, +s or -s), then punctuation.
_AFTER_GROUP = re.compile(r"\)([^\s,)\"]*?)[.;:!?]?(?=[\s,)\"]|$)")
_WEIGHT = re.compile(r"\++|-+|\d+(\.\d*)?|\.\d+")
_MIXED_SIGNS = re.compile(r"\w[+-]*(\+-|-\+)")
_COLON_WEIGHT = re.compile(r":\s*[\d.]+\s*\)")


@functools.cache
def prompt_parser():
    """Compel's prompt parser (compel.prompt_parser, which needs pyparsing alone), without the
    compel package around it, whose import loads diffusers' pipelines (seconds). It is put in
    sys.modules under its own name, so a compel imported later (``compel_package``) uses it."""
    if "compel" in sys.modules:
        return importlib.import_module("compel.prompt_parser")
    source = Path(importlib.util.find_spec("compel").submodule_search_locations[0]) / "prompt_parser.py"
    spec = importlib.util.spec_from_file_location("compel.prompt_parser", source)
    parser = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = parser
    spec.loader.exec_module(parser)
    return parser


@functools.cache
def compel_package():
    """The compel package, imported with transformers' notices held back: compel imports
    diffusers' pipelines, whose image processors (unused here) announce on import that
    torchvision is missing. The verbosity is the caller's again afterwards."""
    import transformers.utils.logging as logging

    verbosity = logging.get_verbosity()
    logging.set_verbosity_error()
    try:
        import compel
    finally:
        logging.set_verbosity(verbosity)
    compel.prompt_parser = prompt_parser()  # bound as an import binds it, also when it came first
    return compel


def apply_template(prompt: str, use_template: bool = True) -> str:
    """The text actually encoded: the prompt inside the authors' template, or as given."""
    return TEMPLATE.format(prompt=prompt) if use_template else prompt


def check_prompt(prompt: str, flag: str) -> None:
    """Refuse an empty or blank prompt."""
    if not isinstance(prompt, str) or not prompt.strip():
        raise InputError(Words(named(flag, prompt, repr(prompt)), ": expected a non-empty text"),
                         expected="a non-empty text")


def check_guidance_prompt(prompt: str, guidance: str, flag: str = "prompt") -> None:
    """What a prompt must be for ``guidance`` before any model is read: not empty, and valid
    weighting syntax for se-sds or none for the plain guidances (which would drop it)."""
    check_prompt(prompt, flag)
    if guidance == "se-sds":
        check_syntax(prompt, flag)
    elif has_weighting(prompt):
        raise InputError(Words(named(flag, prompt, repr(prompt)), ": weighting syntax (word+, (words)1.3) needs ",
                               hint("guidance", "se-sds"), f", {guidance} takes plain text"))


def check_syntax(text: str, flag: str) -> None:
    """Refuse weighting syntax that Compel would misread without telling."""
    def fail(problem: str) -> None:
        raise InputError(Words(named(flag, text, repr(text)), f": {problem}; weighting syntax is word+, word++, "
                               "word-, (some words)1.3"))

    if _OPERATORS.search(text):
        fail("Compel's .blend/.and/.swap/.attend/withLora operators are not supported")
    if _COLON_WEIGHT.search(text):
        fail("(words:1.3) is not Compel syntax, write (words)1.3")
    plain = _ESCAPED.sub("", text)
    depth = 0
    for char in plain:
        depth += {"(": 1, ")": -1}.get(char, 0)
        if depth < 0:
            fail("unbalanced parentheses, a ')' without its '('")
    if depth:
        fail("unbalanced parentheses, a '(' without its ')'")
    if plain.count('"') % 2:
        fail('unbalanced double quotes')
    for match in _AFTER_GROUP.finditer(plain):
        if match.group(1) and not _WEIGHT.fullmatch(match.group(1)):
            fail(f"after ')' expected a weight (a number, + or -), got {match.group(1)!r}")
    if _MIXED_SIGNS.search(plain):
        fail("a weight mixes + and -")


def weighted_fragments(text: str) -> list[tuple[str, float]]:
    """Compel's parse of ``text`` (which passed ``check_syntax``) as (text, weight) pairs.

    "a dragon horn++" -> [("a dragon", 1.0), ("horn", 1.21)].
    """
    parser = prompt_parser()
    conjunction = parser.PromptParser().parse_conjunction(text)
    (prompt,) = conjunction.prompts
    assert isinstance(prompt, parser.FlattenedPrompt) and conjunction.weights == [1.0]
    assert all(type(f) is parser.Fragment for f in prompt.children)
    return [(f.text, f.weight) for f in prompt.children]


def has_weighting(text: str) -> bool:
    """Whether Compel would weight any part of ``text`` differently from 1."""
    parser = prompt_parser()
    try:
        conjunction = parser.PromptParser().parse_conjunction(text)
    except (ValueError, parser.PromptParser.ParsingException):  # e.g. "(a, b).blend(x, y)"
        return False  # Compel cannot read it either: plain text
    return len(conjunction.prompts) != 1 or conjunction.weights != [1.0] or any(
        type(f) is not parser.Fragment or f.weight != 1.0 for f in conjunction.prompts[0].children)


def check_length(tokenizer, pieces: list[str], flag: str, prompt: str, templated: bool) -> None:
    """Refuse a prompt whose encoded text (``pieces``, concatenated) is longer than the text
    encoder's context, bos and eos included. Pieces are tokenized one by one, as Compel
    tokenizes its fragments; past the limit Compel and diffusers would silently truncate."""
    limit = tokenizer.model_max_length
    count = 2 + sum(len(ids) for ids in tokenizer(pieces, add_special_tokens=False).input_ids)
    if count > limit:
        raise InputError(Words(named(flag, prompt, repr(prompt)), f": {count} tokens"
                               f"{' with the template' if templated else ''}, {count - limit} over "
                               f"the text encoder's limit of {limit}"))


def check_inputs(name: str, prompt: str, cfg_scale: float = 100.0, negative_prompt: str = NEGATIVE_PROMPT) -> None:
    """The checks of ``make_guidance`` that need no model (vdm_mitsuba.jobs.checks.check_run makes them
    before any run): the guidance name, the scale, the prompt and its weighting syntax. Each error
    names the API keyword (the CLI names the flag)."""
    if name not in GUIDANCE_NAMES:
        raise InputError.bad_value("guidance", name, f"one of {', '.join(GUIDANCE_NAMES)}")
    if not (isinstance(cfg_scale, (int, float)) and 0 < cfg_scale <= MAX_CFG_SCALE):
        raise InputError.bad_value("cfg_scale", cfg_scale, f"a number in (0, {MAX_CFG_SCALE:g}]")
    check_guidance_prompt(prompt, name, "prompt")
    if has_weighting(negative_prompt):
        raise InputError.bad_value("negative_prompt", negative_prompt, "plain text, the negative prompt is not "
                                   "weighted")


def encode_plain(components, text: str):
    """(1, L, D) last hidden states of ``text`` padded to L tokens, as diffusers' SD pipelines
    build their prompt embeddings (no weighting); ``components`` a DiffusionComponents."""
    import torch

    tokenizer, encoder = components.tokenizer, components.text_encoder
    ids = tokenizer(text, padding="max_length", max_length=tokenizer.model_max_length,
                    truncation=True, return_tensors="pt").input_ids
    with torch.no_grad():
        return encoder(ids.to(encoder.device))[0]


def encode_weighted(components, text: str):
    """(1, L, D) Compel embedding of ``text`` with token weights applied.

    Weight s >= 1 on a token: e_w = e_0 + s (e - e_0) at that token only, e the token's
    embedding in the unweighted prompt, e_0 the empty prompt's at the same position. Weight
    s < 1 (``word-``) Compel does differently: it also blends the whole sequence towards the
    prompt with that word masked out, so every token after it changes.
    LAST_HIDDEN_STATES_NORMALIZED is Compel's choice for SD <= 2.1 (the final layer norm's
    output, which is what SD was trained on).
    """
    import torch

    package = compel_package()
    weighting = package.Compel(tokenizer=components.tokenizer, text_encoder=components.text_encoder,
                               returned_embeddings_type=package.ReturnedEmbeddingsType.LAST_HIDDEN_STATES_NORMALIZED)
    with torch.no_grad():
        return weighting(text)
