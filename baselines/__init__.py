"""Classical baselines for ``DrillString-v0`` / ``DrillStringRig-v0``, one module per family.

* :mod:`baselines.policies` -- the shared machinery (:class:`SurfacePolicy`), the paper's PI (eq. 3) and
  dynamic-WOB (eq. 4) controllers, :func:`paper_gains`;
* :mod:`baselines.softspeed` -- SoftSpeed-style impedance-tuned PI (Kyllingstad & Nessjoen 2009);
* :mod:`baselines.ztorque` -- Z-Torque / soft-torque feedback of the surface string torque (Dwars 2015;
  Javanmardi & Gaspard 1992);
* :mod:`baselines.observer_lqr` -- model-based: Kalman filter on the FE model from the surface channels, LQR on
  the linearised string (``observer-lqr``); :mod:`baselines.observer_lqr_tuning` tunes it per scenario;
* :mod:`baselines.tuning` -- PI and dynamic WOB tuned for the scenario on the fast kernel (cached);
* :mod:`baselines.impedance` -- Z, omega_s and the top's impedance and reflection, from the string;
* :mod:`baselines.reflection` -- the wave-packet reflection check on the linear string;
* :mod:`baselines.registry` -- every baseline by short name (:func:`make_baseline`);
* :mod:`baselines.sweep` -- gain sweeps and stability maps (``python -m baselines.sweep``).
"""

from .observer_lqr import ObserverLQRPolicy
from .policies import DynamicWOBPolicy, PIPolicy, SurfacePolicy, paper_gains
from .softspeed import SoftSpeedPolicy
from .ztorque import ZTorquePolicy

__all__ = ["PIPolicy", "DynamicWOBPolicy", "SurfacePolicy", "SoftSpeedPolicy", "ZTorquePolicy", "ObserverLQRPolicy",
           "paper_gains"]
