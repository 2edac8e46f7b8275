"""The plant core's errors, apart so that the core and the presets both raise them without
importing each other."""


class ParameterError(ValueError):
    """A parameter value is impossible; the message names the parameter."""


class ProfileError(ValueError):
    """A tabulated impact profile is missing or malformed; the message names file and line."""


class StateError(ValueError):
    """A state given to ``BallScrewAxis.set_state`` is not one the plant produces; the message names
    the field (the C twin's restore check, model_check_state, says the same)."""
