"""The compose-pipeline engine: config, stage contract, stage graph, artifact store, cache keys, executors, CLI.

Nothing in this package knows about any particular stage; stages are found through the
``compose.stages`` entry-point group (see ``pipeline.registry``).
"""
