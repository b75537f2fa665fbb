"""The sketchmotion command-line interface (installed as the ``sketchmotion_cli`` package)."""
