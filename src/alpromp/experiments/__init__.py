"""The paper's experiments reproduced in simulation (see :mod:`alpromp.experiments.reproduce`)."""
