"""Dense geometry of the ``pointmap`` stage: name -> module (each holds ``Params`` and ``Backend``, see ``base``)."""

from workers.backends import BackendRegistry

POINTMAP_BACKENDS = BackendRegistry(
    "pointmap",
    default="depth",
    modules={
        "depth": "workers.backends.pointmap.depth",
        "vggt": "workers.backends.pointmap.multiview",
        "pi3": "workers.backends.pointmap.multiview",
        "flow3r": "workers.backends.pointmap.multiview",
        "rgbd": "workers.backends.pointmap.rgbd",
        "synthetic": "workers.backends.pointmap.synthetic",
    },
)
