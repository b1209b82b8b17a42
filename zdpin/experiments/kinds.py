"""The names of the noise experiment's arms and noise kinds: a light module the CLI's parser reads.

:mod:`zdpin.experiments.noise` (which imports Pinocchio) defines the arms themselves under these
names; ``zdpin --help`` builds its parser from this module alone.
"""

from __future__ import annotations

#: The noise kinds of the experiment (a baseline without noise first), as noise specs.
NOISES: dict[str, str | None] = {
    "none": None,
    "constant": "constant:0.5",
    "linear": "linear:0,0.2",
    "uniform": "uniform:0.5,1",
    "harmonic": "harmonic:0.5,3",
}

#: The arms of the experiment, in order: the keys of :data:`zdpin.experiments.noise.CASES`.
CASE_NAMES: tuple[str, ...] = ("S1", "S2", "panda")
