"""gdgaco-mav: energy-, terrain- and traffic-aware mission planning (GDGACO) over MAVLink.

Layers (imports run one way, down): ``geo``/``energy`` → ``world`` → ``plan``/``sim`` →
``mission`` → ``link`` → ``companion``/``experiments`` → ``cli``. See ``docs/architecture.md``.
"""

__version__ = "0.1.0"
