"""The project's own ``compose`` commands beyond the engine's verbs: ``synth``, ``import``, ``eval`` and
``train``. Each module holds one command function; they are registered in the ``compose.commands``
entry-point group (``pyproject.toml``), the same way any installed package can add a command."""
