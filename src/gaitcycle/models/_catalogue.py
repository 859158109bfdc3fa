"""The built-in models' descriptions: parameters (units, defaults, valid ranges), catalogued gaits, titles.

The one place they are written: each model module (``_simplest``, ``_rimless``,
``_compass``, ``_torso3``, where the equations and their derivation live) builds its
``Model`` from its entry here, and ``gaitcycle models`` prints these without building any
model, so without importing JAX. ``BUILTIN`` maps a name to ``(info, module)``.
"""

from __future__ import annotations

import math

from .info import GaitInfo, ModelInfo, Param

# --------------------------------------------------------------------------- simplest walker

SIMPLEST = ModelInfo(
    name="simplest",
    title="Simplest passive walker (Garcia et al. 1998)",
    citation="Garcia, Chatterjee, Ruina, Coleman, J. Biomech. Eng. 120 (1998); Makarenkov, eqs. (1.1)-(1.2)",
    state_names=("theta", "theta_dot", "phi", "phi_dot"),
    params=(
        Param("slope", 0.009, "rad", "ground slope γ (downhill positive)", low=0.0, high=0.5, angle=True, symbol="γ",
              hint="the passive walker gains the energy it loses at impacts only walking downhill, so use 0 < slope "
                   "(gaits exist up to about 0.019)"),
    ),
    gaits={
        "long": GaitInfo(1, "long-period gait (stable for slope below about 0.015)", {"slope": 1e-5}),
        "short": GaitInfo(1, "short-period gait (unstable)", {"slope": 1e-5}),
    },
    fall_text="the hip reached the ground (|θ − γ| = π/2)",
    # lengths in l, time dimensionless (in units of √(l/g)), so angular velocities are rad per √(l/g)
    units={"time": "1", "theta_dot": "rad/√(l/g)", "phi_dot": "rad/√(l/g)"},
)

# --------------------------------------------------------------------------- rimless wheel

RIMLESS = ModelInfo(
    name="rimless",
    title="Rimless wheel (McGeer 1990)",
    citation="McGeer, Int. J. Robot. Res. 9 (1990); Coleman, Chatterjee, Ruina, Dyn. Stab. Syst. 12 (1997)",
    state_names=("theta", "theta_dot"),
    params=(
        Param("slope", 0.08, "rad", "ground slope γ", low=0.0, high=1.5, angle=True, symbol="γ",
              hint="the wheel rolls steadily only downhill"),
        Param("alpha", 0.4, "rad", "half the angle between spokes α", low=0.0, high=0.7853981633974483,
              angle=True, symbol="α", hint="cos 2α must be positive for the wheel to keep rolling"),
        Param("gravity", 9.81, "m/s^2", "gravitational acceleration g", low=0.0, symbol="g"),
        Param("leg_length", 1.0, "m", "spoke length l", low=0.0, symbol="l"),
    ),
    gaits={"steady": GaitInfo(1, "steady rolling, one spoke per step")},
    fall_text="the wheel rolled back onto the spoke it started on",
)

# --------------------------------------------------------------------------- compass gait

COMPASS_SLOPE = math.radians(2.87)  # the paper's slope ψ = 2.87°, of its gait (29)
COMPASS_SLOPE_ASYMMETRIC = math.radians(4.5)  # past the period doubling near 4.4°

COMPASS = ModelInfo(
    name="compass",
    title="Compass-gait biped (Goswami et al. 1998)",
    citation="Goswami, Thuilot, Espiau, Int. J. Robot. Res. 17 (1998); Freidovich, Mettin, Shiriaev, Spong, "
             "eqs. (1)-(4), (10), (22)",
    state_names=("q1", "q2", "q1_dot", "q2_dot"),
    params=(
        Param("hip_mass", 10.0, "kg", "hip mass m_H", low=0.0, symbol="m_H", hint="masses must be positive"),
        Param("leg_mass", 5.0, "kg", "mass m of each leg", low=0.0, symbol="m", hint="masses must be positive"),
        Param("a", 0.5, "m", "foot to leg mass", low=0.0, symbol="a", hint="lengths must be positive"),
        Param("b", 0.5, "m", "leg mass to hip", low=0.0, symbol="b", hint="lengths must be positive"),
        Param("leg_length", 1.0, "m", "leg length l = a + b", low=0.0, symbol="l", hint="lengths must be positive"),
        Param("gravity", 9.81, "m/s^2", "gravitational acceleration g", low=0.0, symbol="g",
              hint="gravity must be positive"),
        Param("slope", COMPASS_SLOPE, "rad", "ground slope ψ (downhill positive)", low=-0.5 * math.pi,
              high=0.5 * math.pi, angle=True, symbol="ψ",
              hint="|slope| must be below 90 deg; passive gaits exist for small downhill slopes"),
    ),
    gaits={
        "stable": GaitInfo(1, "symmetric gait on the larger-|d| root of (22); stable for slope below about 4.4 deg",
                           {"slope": COMPASS_SLOPE}),
        "unstable": GaitInfo(1, "symmetric gait on the smaller-|d| root of (22); always unstable",
                             {"slope": COMPASS_SLOPE}),
        "asymmetric": GaitInfo(2, "asymmetric (period-2) gait past the period doubling, slope above about 4.4 deg",
                               {"slope": COMPASS_SLOPE_ASYMMETRIC}),
    },
    fall_text="the hip reached the ground (|q1 + slope| = pi/2)",
)

# --------------------------------------------------------------------------- three-link biped with a torso

# I3 and r3 are not printed. Two readings identify them (theory.torso3.identify, docs/torso3.md):
# "tq" fits the printed step time T = 0.2310 s and Q* = 2.4408; "impact" fits the impact group
# J = q̇1(0)/q̇1(T) = 1.5623/1.8599 and q̇3(0)/q̇1(0) = 0.8015/1.5623, each for both readings of
# the leg inertia I (printed 0.406; 0.0406 is the physically possible one). The default is the
# impact reading with I = 0.0406, the only one that is regular (min f_σ / f_σ(q1(0)) = 0.51), keeps
# a positive ground reaction along the nominal step and has a non-empty basin.
TORSO3_IDENTIFIED = {
    ("tq", 0.406): (0.5482937233891627, 0.21450761168692578),
    ("tq", 0.0406): (0.4986890352792244, 0.2670660372656779),
    ("impact", 0.406): (0.26339473940905833, 0.12683001067737024),
    ("impact", 0.0406): (0.23643222257792434, 0.10144810232030556),
}
TORSO3_I_PRINTED = 0.406
TORSO3_I_DEFAULT = 0.0406
TORSO3_READING_DEFAULT = "impact"
TORSO3_FRICTION = 0.8  # stated Coulomb coefficient for the unilateral contact (the nominal step needs 0.64)
_I3, _R3 = TORSO3_IDENTIFIED[(TORSO3_READING_DEFAULT, TORSO3_I_DEFAULT)]

TORSO3 = ModelInfo(
    name="torso3",
    title="Three-link biped with a heavy torso (Fridman, Aoustin, Plestan)",
    citation="Fridman, Aoustin, Plestan, model (2), impact (5)-(6), reference (29)-(30), zero dynamics (31)-(39)",
    state_names=("q1", "q2", "q3", "q1_dot", "q2_dot", "q3_dot"),
    params=(
        Param("m", 0.4, "kg", "mass of each leg", low=0.0, symbol="m", hint="masses must be positive"),
        Param("I", TORSO3_I_DEFAULT, "kg m^2",
              "leg inertia about its centre of mass (printed 0.406, read as 0.0406; docs/torso3.md)", low=0.0,
              closed="low", symbol="I", hint="inertias cannot be negative"),
        Param("r", 0.215, "m", "hip to leg centre of mass", low=0.0, symbol="r", hint="r must lie on the leg, 0 < r < L"),
        Param("L", 0.68, "m", "leg length", low=0.0, symbol="L", hint="lengths must be positive"),
        Param("m3", 10.0, "kg", "torso mass", low=0.0, symbol="m_3", hint="masses must be positive"),
        Param("I3", _I3, "kg m^2", "torso inertia about its centre of mass (identified)", low=0.0, closed="low",
              symbol="I_3", hint="inertias cannot be negative"),
        Param("r3", _R3, "m", "hip to torso centre of mass (identified)", low=0.0, closed="low", symbol="r_3",
              hint="the torso's centre of mass is above the hip, r3 >= 0"),
        Param("g", 9.81, "m/s^2", "gravitational acceleration", low=0.0, symbol="g", hint="gravity must be positive"),
        Param("q1_0", 0.2269, "rad", "stance-leg angle at the start of a step, q1(0) = -q1(T)", low=0.0,
              high=0.5 * math.pi, angle=True, symbol="q_1(0)", hint="the step needs 0 < q1_0 < 90 deg"),
        Param("q3_0", -0.1396, "rad", "torso angle at the start and end of a step", low=-0.5 * math.pi,
              high=0.5 * math.pi, angle=True, symbol="q_3(0)", hint="|q3_0| must be below 90 deg"),
        Param("q3_mid", 0.2094, "rad", "torso angle at q1 = 0", low=-0.5 * math.pi, high=0.5 * math.pi, angle=True,
              symbol="q_3(mid)", hint="|q3_mid| must be below 90 deg"),
        Param("kp", 2500.0, "1/s^2", "output stiffness of the tracking law", low=0.0, symbol="k_p",
              hint="the PD gains must be positive"),
        Param("kd", 100.0, "1/s", "output damping of the tracking law", low=0.0, symbol="k_d",
              hint="the PD gains must be positive"),
        Param("friction", TORSO3_FRICTION, "1", "Coulomb friction coefficient at the stance foot (unilateral contact)",
              low=0.0, symbol="mu_f", hint="the friction coefficient must be positive"),
    ),
    gaits={"nominal": GaitInfo(1, "the reference gait (29)-(30): fixed point Q* of the 1-D map (37)")},
    fall_text="the biped fell back (the stance leg turned back, qdot1 = 0)",
)

# --------------------------------------------------------------------------- kneed passive walker

KNEED_SLOPE = 0.0504  # Hsu Chen's slope (rad), of her stable gait

KNEED = ModelInfo(
    name="kneed",
    title="Kneed passive walker (McGeer 1990; Hsu Chen 2007)",
    citation="McGeer, Passive walking with knees, IEEE ICRA (1990); Hsu Chen, Passive dynamic walking with "
             "knees: a point foot model, MIT (2007)",
    state_names=("q1", "q2", "q3", "q1_dot", "q2_dot", "q3_dot"),
    params=(
        Param("a1", 0.375, "m", "shank: foot to shank mass", low=0.0, symbol="a_1", hint="lengths must be positive"),
        Param("b1", 0.125, "m", "shank: shank mass to knee", low=0.0, symbol="b_1", hint="lengths must be positive"),
        Param("a2", 0.175, "m", "thigh: knee to thigh mass", low=0.0, symbol="a_2", hint="lengths must be positive"),
        Param("b2", 0.325, "m", "thigh: thigh mass to hip", low=0.0, symbol="b_2", hint="lengths must be positive"),
        Param("hip_mass", 0.5, "kg", "hip mass m_H", low=0.0, symbol="m_H", hint="masses must be positive"),
        Param("thigh_mass", 0.5, "kg", "mass m_t on each thigh", low=0.0, symbol="m_t", hint="masses must be positive"),
        Param("shank_mass", 0.05, "kg", "mass m_s on each shank", low=0.0, symbol="m_s",
              hint="masses must be positive"),
        Param("gravity", 9.81, "m/s^2", "gravitational acceleration g", low=0.0, symbol="g",
              hint="gravity must be positive"),
        Param("slope", KNEED_SLOPE, "rad", "ground slope γ (downhill positive)", low=-0.5 * math.pi,
              high=0.5 * math.pi, angle=True, symbol="γ",
              hint="|slope| must be below 90 deg; passive gaits exist for small downhill slopes"),
    ),
    gaits={
        "period1": GaitInfo(1, "Hsu Chen's period-1 gait: knee bends after heel strike, locks mid-swing",
                            {"slope": KNEED_SLOPE}),
    },
    fall_text="the hip reached the ground (|q1 + slope| = pi/2), the free knee hyperextended, or the locked swing "
              "leg swung back behind the stance leg",
    domains=(("knee free", ("q1", "q2", "q3", "q1_dot", "q2_dot", "q3_dot"), "knee strike"),
             ("knee locked", ("q1", "q2", "q1_dot", "q2_dot"), "heel strike")),
)

# --------------------------------------------------------------------------- spring-loaded inverted pendulum runner

SLIP_ALPHA0 = math.radians(68.0)  # inside the self-stable band (66.31 to 68.85 deg at these values, docs/slip.md)

SLIP = ModelInfo(
    name="slip",
    title="Spring-loaded inverted pendulum runner (Blickhan 1989; Seyfarth et al. 2002)",
    citation="Blickhan, J. Biomech. 22 (1989); Seyfarth, Geyer, Guenther, Blickhan, J. Biomech. 35 (2002)",
    state_names=("x", "y", "x_dot", "y_dot"),
    params=(
        Param("mass", 80.0, "kg", "point mass m", low=0.0, symbol="m", hint="the mass must be positive"),
        Param("leg_length", 1.0, "m", "rest length of the spring leg l0", low=0.0, symbol="l_0",
              hint="the leg's rest length must be positive"),
        Param("stiffness", 20000.0, "N/m", "leg stiffness k", low=0.0, symbol="k", hint="the stiffness must be positive"),
        Param("gravity", 9.81, "m/s^2", "gravitational acceleration g", low=0.0, symbol="g",
              hint="gravity must be positive"),
        Param("alpha0", SLIP_ALPHA0, "rad", "angle of attack α0: the leg's angle from the horizontal at touchdown",
              low=0.0, high=0.5 * math.pi, angle=True, symbol="α_0",
              hint="the leg must point down and forward at touchdown, 0 < alpha0 < 90 deg"),
        Param("h0", 1.0, "m", "reference apex height: the system energy is E = m (g h0 + v0^2 / 2)", low=0.0,
              closed="low", symbol="h_0", hint="the reference apex height cannot be negative"),
        Param("v0", 5.0, "m/s", "forward speed at an apex of height h0 (fixes the system energy with h0)", low=0.0,
              symbol="v_0", hint="the runner must move forward, v0 > 0"),
    ),
    gaits={
        "period1": GaitInfo(1, "period-1 running, one stance per stride, apex to apex; self-stable for alpha0 "
                               "between about 66.31 and 68.85 deg at the default energy", {"alpha0": SLIP_ALPHA0}),
    },
    fall_text="the runner fell: the mass reached the ground, or it stopped or fell back in stance",
    domains=(("descent", ("x", "y", "x_dot", "y_dot"), "touchdown"),
             ("stance", ("r", "theta", "r_dot", "theta_dot", "x_foot"), "take-off"),
             ("ascent", ("x", "y", "x_dot", "y_dot"), "apex")),
    units={"time": "s", "x": "m", "y": "m", "r": "m", "x_foot": "m", "theta": "rad"},
)

# --------------------------------------------------------------------------- powered simplest walker

POWERED = ModelInfo(
    name="powered",
    title="Powered simplest walker: push-off and hip spring (Kuo 2002)",
    citation="Kuo, J. Biomech. Eng. 124 (2002) 113-120; Garcia, Chatterjee, Ruina, Coleman, J. Biomech. Eng. 120 (1998)",
    state_names=("theta", "theta_dot", "phi", "phi_dot"),
    params=(
        Param("push_off", 0.04, "1", "push-off impulse P along the trailing leg, in units of M sqrt(g l)", low=0.0,
              high=1.0, closed="low", symbol="P",
              hint="the push-off pushes the hip away from the trailing foot, 0 <= P < 1 (level gaits need P > 0)"),
        Param("hip_stiffness", 0.0, "1", "hip spring stiffness κ on the swing leg, in units of m g l", low=0.0,
              high=100.0, closed="low", symbol="κ", hint="the spring pulls the swing leg towards the stance leg, "
                                                            "0 <= hip_stiffness < 100"),
        Param("slope", 0.0, "rad", "ground slope γ (downhill positive; 0 is level ground)", low=-0.5, high=0.5,
              angle=True, symbol="γ", hint="|slope| must be below 0.5 rad"),
    ),
    gaits={"long": GaitInfo(1, "long-period gait (near Garcia's long gait at κ = 0; the small-angle step time τ(κ))",
                            {"slope": 0.0, "push_off": 0.01})},
    fall_text="the hip reached the ground (|θ − γ| = π/2)",
    # lengths in l, time dimensionless (in units of √(l/g)), so angular velocities are rad per √(l/g)
    units={"time": "1", "theta_dot": "rad/√(l/g)", "phi_dot": "rad/√(l/g)"},
)

#: name -> (description, the private module that builds the model from it)
BUILTIN = {
    "simplest": (SIMPLEST, "gaitcycle.models._simplest"),
    "rimless": (RIMLESS, "gaitcycle.models._rimless"),
    "compass": (COMPASS, "gaitcycle.models._compass"),
    "torso3": (TORSO3, "gaitcycle.models._torso3"),
    "kneed": (KNEED, "gaitcycle.models._kneed"),
    "slip": (SLIP, "gaitcycle.models._slip"),
    "powered": (POWERED, "gaitcycle.models._powered"),
}
