"""The controller blocks, one a file: a compiled step and the LeafSystem
that calls it."""
