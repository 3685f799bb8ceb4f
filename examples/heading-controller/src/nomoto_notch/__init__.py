"""An odrc controller plug-in kept outside odrc: a Nomoto-model PD with a wave notch filter.

Installed, it is the controller ``nomoto-notch`` of every odrc command (its entry point in
``pyproject.toml``); uninstalled, ``--controller nomoto_notch:NomotoNotchPD`` names it.
"""

from .controller import NomotoNotchPD, nomoto_pd_gains, wave_notch_frequency

__all__ = ["NomotoNotchPD", "nomoto_pd_gains", "wave_notch_frequency"]
