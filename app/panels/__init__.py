"""The dashboard's panels: one module each, given what it needs as arguments and
callbacks, never the session. :mod:`app.session` builds them and wires them together.

The settings folders (controller, robot, motor, plant, step) build their widgets in
``__init__`` (units in the labels), report every user change through ``on_change`` and
offer ``value()`` (a validated config section, or a :class:`~sim.errors.ConfigError`
naming the field) and ``show(section)`` (put a section's values into the widgets).
"""
