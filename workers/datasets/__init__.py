"""Ground-truth corpora: the on-disk schema, and loaders that convert public datasets into it."""
