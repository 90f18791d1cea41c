"""Hand estimators of the ``hands`` stage: name -> module (each holds ``Params`` and ``Backend``, see ``base``)."""

from workers.backends import BackendRegistry

HANDS_BACKENDS = BackendRegistry(
    "hands",
    default="mediapipe",
    modules={
        "mediapipe": "workers.backends.hands.mediapipe",
        "wilor": "workers.backends.hands.wilor",
        "provided": "workers.backends.hands.provided",
        "synthetic": "workers.backends.hands.synthetic",
    },
)
