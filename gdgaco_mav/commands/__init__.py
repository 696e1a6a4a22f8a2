"""Sub-commands of the ``gdgaco-mav`` CLI (layer 7): one module each, ``add_parser`` + ``run``."""
