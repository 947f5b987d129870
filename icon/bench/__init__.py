"""Benchmarks: ``python -m icon.bench NAME`` prints progress, then one JSON object as its
last line. Benchmarks are kept apart from the tests; targets live in the issues."""


def synthetic_data_arguments(parser) -> None:
    """The options of a bench that makes synthetic people: which garments and which look
    (default: the generator's, :class:`icon.synth.generate.SynthSettings`)."""
    from icon.synth.generate import CLOTH_MODELS, LOOKS

    parser.add_argument("--cloth", choices=CLOTH_MODELS, default=None,
                        help="garments: cloth (drape) or offset layers (generator version 1)")
    parser.add_argument("--look", choices=LOOKS, default=None,
                        help="shading: photo, or plain (generator version 1)")


def data_settings(cloth: str | None, look: str | None) -> dict:
    """The :class:`~icon.synth.generate.SynthSettings` fields a bench's options set."""
    return {k: v for k, v in (("cloth", cloth), ("look", look)) if v is not None}
