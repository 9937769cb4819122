"""Physical constants, each with its source.

Rotary-wing propulsion constants are those of Zeng, Xu & Zhang, "Energy minimization for
wireless communication with rotary-wing UAV", IEEE Trans. Wireless Commun. 18(4), 2019, Table I,
which the paper (Omoniwa et al., arXiv 2106.00845, Eq. 5) uses.
"""

from __future__ import annotations

import math

# --- Zeng et al. 2019, Table I -------------------------------------------------------------
AIRCRAFT_WEIGHT_N = 20.0  # W, aircraft weight (N)
AIR_DENSITY_KGM3 = 1.225  # rho (kg/m^3)
ROTOR_SOLIDITY = 0.05  # s (dimensionless)
ROTOR_DISC_AREA_M2 = 0.503  # A (m^2)
PROFILE_DRAG_COEFF = 0.012  # delta (dimensionless)
BLADE_ANGULAR_VELOCITY_RADS = 300.0  # Omega (rad/s)
ROTOR_RADIUS_M = 0.4  # R (m)
INDUCED_POWER_CORRECTION = 0.1  # k (dimensionless)
FUSELAGE_DRAG_RATIO = 0.6  # d0 (dimensionless)

#: Tip speed of the rotor blade, U_tip = Omega R (m/s).
TIP_SPEED_MPS = BLADE_ANGULAR_VELOCITY_RADS * ROTOR_RADIUS_M
#: Blade profile power in hover, P0 = (delta/8) rho s A Omega^3 R^3 (W); about 79.86 W.
BLADE_PROFILE_POWER_W = (
    PROFILE_DRAG_COEFF
    / 8.0
    * AIR_DENSITY_KGM3
    * ROTOR_SOLIDITY
    * ROTOR_DISC_AREA_M2
    * BLADE_ANGULAR_VELOCITY_RADS**3
    * ROTOR_RADIUS_M**3
)
#: Induced power in hover, Pi = (1 + k) W^1.5 / sqrt(2 rho A) (W); about 88.63 W.
INDUCED_POWER_W = (
    (1.0 + INDUCED_POWER_CORRECTION) * AIRCRAFT_WEIGHT_N**1.5 / math.sqrt(2.0 * AIR_DENSITY_KGM3 * ROTOR_DISC_AREA_M2)
)
#: Mean rotor induced velocity in hover, v0 = sqrt(W / (2 rho A)) (m/s); about 4.03 m/s.
INDUCED_VELOCITY_MPS = math.sqrt(AIRCRAFT_WEIGHT_N / (2.0 * AIR_DENSITY_KGM3 * ROTOR_DISC_AREA_M2))

# --- Radio (our defaults; the paper gives no numbers, see scenarios/paper/*.toml) ----------
#: Thermal noise density at 290 K (dBm/Hz).
THERMAL_NOISE_DBM_PER_HZ = -174.0

# --- Messages between UAVs (ours) ------------------------------------------------------------
#: Bits a broadcast adds to carry its sender's position (``sensing.neighbours = "messages"``):
#: x, y and h each as an unsigned 16-bit count of decimetres, i.e. 0-6553.5 m at 0.1 m -- the
#: paper's 1 km area and 400 m ceiling with room to spare, at a resolution far below the 20 m
#: step and the 200 m distance bins (so the simulation carries the exact position and does not
#: model the 5 cm rounding). 3 x 16 = 48 bits, added to E = ``broadcast.message_bits``.
POSITION_BITS = 3 * 16
