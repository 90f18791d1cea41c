"""Pipeline stages, one module each; registered under the ``compose.stages`` entry point."""
