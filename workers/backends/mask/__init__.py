"""Object segmenters of the ``mask`` stage: name -> module (each holds ``Params`` and ``Backend``, see ``base``)."""

from workers.backends import BackendRegistry

MASK_BACKENDS = BackendRegistry(
    "mask",
    default="classical",
    modules={
        "classical": "workers.backends.mask.classical",
        "rgbd": "workers.backends.mask.rgbd",
        "sam3": "workers.backends.mask.sam3",
        "sam2": "workers.backends.mask.sam2",
        "provided": "workers.backends.mask.provided",
        "synthetic": "workers.backends.mask.synthetic",
    },
)
