"""The configuration framework: options declared once as frozen dataclasses, turned into flags,
config-file keys and --help."""
