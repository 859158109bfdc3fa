"""The ``gaitcycle`` command line. Commands live in one module each; ``main`` wires them."""
