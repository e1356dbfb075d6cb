"""Closures of the theory, written once and shared by every model.

Each function is a numba ufunc (``numba.vectorize``): it broadcasts over NumPy arrays
in plain Python *and* can be called with scalars from inside compiled (njit) right-hand
sides. The ufuncs are *lazy* (no signature given): nothing is compiled when this module
is imported; a function is compiled for the argument types of its first call, and that
machine code is cached on disk (``cache=True``), so a later process loads it instead of
compiling. (Eager signatures cost ~0.75 s per import even with a warm cache.) Equation names refer to the ``\\label``s of Aranson & Tsimring, PRE 65, 061303
(2002); corrections follow ``docs/paper-notes.md``.

Contents
--------
op_reaction(rho, delta)          ρ(1−ρ)(ρ−δ)                         Eq. (op-eq1a)
op_reaction_deficit(u, delta)    the same for u = 1−ρ, cancellation-free
slope_delta(delta0, beta, h_x)   δ = δ0 − β ∂x h                     Eq. (beta)
growth_rate(h, delta)            λ = δ − 1 − π²/(4h²)                Eq. (lambda0)
quadratic_coefficient(delta)     8(2−δ)/(3π)                         Eq. (A1)
alpha_from_mu(mu)                α = 2μ(π²−8)/π³  ≈ 0.1206 μ         Eq. (conser)
alpha_bar_from_mu(mu)            ᾱ = μ(3π²−16)/(3π³) ≈ 0.1463 μ      Eq. (A1)
source_F(z0, delta)              F(z0, δ), stable at small z0        Eq. (F1)
convection_G_tanh(z0)            G(z0), tanh fit (paper default)     Eq. (G1)
convection_G_definition(z0)      G(z0) from the paper's definitions   Eqs. (barz1),(vel1),(vz)
flux_f(z0)                       f = z0 (z0² + 2π²)                  Eq. (ff)
flux_coefficient(mu, beta)       μβ/3, J = (μβ/3) f(z0)               Eqs. (h2), (delta)
couette_delta(S, S0)             δ = S² − S0²                        Eq. (op-eq_couette1)
couette_stress_rate(S, I, W, Γ)  Ṡ = Γ(W − S·I), I = ∫(1−ρ)dz         Eqs. (v1), (sigma3)
mohr_coulomb_delta_3d(...)       δ(y) between vertical plates        Eq. (mcc)
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "op_reaction",
    "op_reaction_deficit",
    "slope_delta",
    "growth_rate",
    "quadratic_coefficient",
    "alpha_from_mu",
    "alpha_bar_from_mu",
    "source_F",
    "source_F_closed_form",
    "F_SERIES_THRESHOLD",
    "convection_G_tanh",
    "G_SMALL_Z0_SLOPE",
    "convection_G_definition",
    "G_DEFINITION_TABLE",
    "flux_f",
    "flux_coefficient",
    "couette_delta",
    "couette_stress_rate",
    "mohr_coulomb_delta_3d",
]

_PI2 = math.pi**2
_C_QUAD = 8.0 / (3.0 * math.pi)
_PI2_4 = _PI2 / 4.0
_SQRT2 = math.sqrt(2.0)

_vec = numba.vectorize(cache=True)  # lazy: compiled (or loaded from the cache) at first use


@_vec
def op_reaction(rho, delta):
    """Local term ρ(1−ρ)(ρ−δ) of the order-parameter equation, Eq. (op-eq1a)."""
    return rho * (1.0 - rho) * (rho - delta)


@_vec
def op_reaction_deficit(u, delta):
    """The OP reaction −ρ(1−ρ)(ρ−δ) for the solid deficit u = 1−ρ, written without
    cancellation: −u(1−u)(1−u−δ). (``op_reaction(1−u, δ)`` would form 1−(1−u) and lose
    every digit of a tiny u, e.g. the fluidity remnant of a Couette stick phase.)"""
    return -u * (1.0 - u) * (1.0 - u - delta)


@_vec
def slope_delta(delta0, beta, h_x):
    """Mohr–Coulomb slope parameter of a chute, δ = δ0 − β ∂x h, Eq. (beta)."""
    return delta0 - beta * h_x


@_vec
def growth_rate(h, delta):
    """Growth rate of the most dangerous mode, λ(h, δ) = δ − 1 − π²/(4h²), Eq. (lambda0)."""
    return delta - 1.0 - _PI2_4 / (h * h)


@_vec
def quadratic_coefficient(delta):
    """Coefficient 8(2−δ)/(3π) of A² in the amplitude equation, Eq. (A1)."""
    return _C_QUAD * (2.0 - delta)  # a multiplication: no division in compiled loops


@_vec
def alpha_from_mu(mu):
    """α = 2μ(π²−8)/π³ of the mass-conservation law, Eq. (conser)."""
    return 2.0 * mu * (_PI2 - 8.0) / math.pi**3


@_vec
def alpha_bar_from_mu(mu):
    """ᾱ = μ(3π²−16)/(3π³) of the convective term of Eq. (A1) (paper-notes: needs both
    the v_x ρ_x and v_z ρ_z parts)."""
    return mu * (3.0 * _PI2 - 16.0) / (3.0 * math.pi**3)


# --- F(z0, δ), Eq. (F1) ---------------------------------------------------------------
# The closed form cancels catastrophically for small z0 (two 3/z0 terms cancel,
# paper-notes). Below F_SERIES_THRESHOLD we use its Taylor series F = Σ (a_k + δ b_k) z0^k,
# coefficients derived symbolically (sympy) from Eq. (F1) itself:
#   F = (δ−1) z0 + (√2/6)(2−δ) z0² − z0³/15 − (√2/180)(2−δ) z0⁴ + z0⁵/210 + …
# The series converges for z0 < 2π/√2 ≈ 4.44; truncated after z0^16 its error at the
# threshold 0.5 is ~1e-14 relative, while the closed form there loses at most ~1e-14.
F_SERIES_THRESHOLD = 0.5
_F_SERIES_A = (
    -1.0,
    0.4714045207910317,
    -0.06666666666666667,
    -0.015713484026367724,
    0.004761904761904762,
    0.0007482611441127487,
    -0.00031746031746031746,
    -3.741305720563743e-05,
    2.0041686708353376e-05,
    1.8895483437190624e-06,
    -1.2174774079535985e-06,
    -9.565405901171224e-08,
    7.194451638896083e-08,
    4.8449957531258006e-09,
    -4.16523914812119e-09,
    -2.454390705750143e-10,
)
_F_SERIES_B = (
    1.0,
    -0.23570226039551584,
    0.0,
    0.007856742013183862,
    0.0,
    -0.00037413057205637435,
    0.0,
    1.8706528602818716e-05,
    0.0,
    -9.447741718595312e-07,
    0.0,
    4.782702950585612e-08,
    0.0,
    -2.4224978765629003e-09,
    0.0,
    1.2271953528750716e-10,
)
_FA = np.array(_F_SERIES_A)
_FB = np.array(_F_SERIES_B)


@_vec
def source_F_closed_form(z0, delta):
    """Eq. (F1) as printed (with s = exp(√2 z0)); inaccurate for small z0 — use
    `source_F`. Kept for tests and documentation."""
    sm1 = math.expm1(_SQRT2 * z0)
    return (
        6.0 / (_SQRT2 * sm1)
        + (2.0 * delta - 1.0) / _SQRT2
        - 2.0 * z0 / sm1 * (3.0 / sm1 + delta + 1.0)
    )


@_vec
def source_F(z0, delta):
    """Source term F(z0, δ) of the fluidized-depth equation, Eq. (F1).

    F = 6/(√2(s−1)) + (2δ−1)/√2 − 2z0/(s−1) · (3/(s−1) + δ + 1),  s = exp(√2 z0).
    Limits (Eq. Fz): F ≈ (δ−1) z0 for z0 ≪ 1, F → √2(δ−½) for z0 ≫ 1. Evaluated by
    its Taylor series below ``F_SERIES_THRESHOLD`` (no cancellation), in closed form
    above, and as the exact limit √2(δ−½) once exp(−√2 z0) underflows. F(0) = 0.
    """
    if z0 < F_SERIES_THRESHOLD:
        # Horner scheme in z0 for Σ_{k=1}^{16} (a_k + δ b_k) z0^k
        acc = 0.0
        for k in range(15, -1, -1):
            acc = acc * z0 + (_FA[k] + delta * _FB[k])
        return acc * z0
    # No large-z0 cut-off: the closed form keeps the exponentially small corrections
    # ~z0 e^{-√2 z0}, which are all of F at δ = ½ (a former cut-off at z0 = 40 returned
    # exactly 0 there, relative error 1). expm1 overflows to inf beyond z0 ≈ 502, where
    # the corrections underflow anyway.
    sm1 = math.expm1(_SQRT2 * z0) if z0 < 500.0 else math.inf
    return (
        6.0 / (_SQRT2 * sm1)
        + (2.0 * delta - 1.0) / _SQRT2
        - 2.0 * z0 / sm1 * (3.0 / sm1 + delta + 1.0)
    )


G_SMALL_Z0_SLOPE = (12.0 - _PI2) / (3.0 * _SQRT2)  # ≈ 0.5021, Eq. (Gz)


@_vec
def convection_G_tanh(z0):
    """Convection coefficient G(z0) = (π²/3) tanh((12−π²) z0 / (π²√2)), Eq. (G1).

    The paper's interpolation (always positive); the deep-layer figures were computed
    with it (paper-notes item 4).
    """
    return _PI2 / 3.0 * math.tanh((12.0 - _PI2) / (_PI2 * _SQRT2) * z0)


# --- G(z0) from the paper's definitions (paper-notes items 3 and 4) -------------------------
# G(z0) = −(1/μ) ∫_{−∞}^0 [v_x ∂_{z0}ρ + (v_z/∂x z0) ∂_zρ] dz for the ansatz Eq. (front1),
# with v_x from Eq. (vel1) and v_z from Eq. (vz) read with ζ∂_{z0}(1−ρ) (NOTES item 3).
# Computed by quadrature in pde_granular.theory.drum.convection_G_quadrature (which also
# regenerates this table: build_G_definition_table) and stored as piecewise Chebyshev
# series on 12 segments of width 5 covering 0 ≤ z0 ≤ 60 (24 coefficients each). On the
# first segment the series represents G(z0)/z0 (even, smooth) so that G keeps full
# relative accuracy as z0 → 0 (G ≈ 0.5021 z0, Eq. Gz). Beyond z0 = 60, G = −π²/3 to
# 1e-13. Measured error of the table against the quadrature: < 1e-12 absolute
# (tests/test_closures.py). G changes sign at z0 ≈ 2.83 and tends to −π²/3, unlike the
# always-positive fit (G1).
_G_SEG_WIDTH = 5.0
G_DEFINITION_TABLE = np.array(
    (
        (
            0.09673574683929598,
            -0.4442946948799078,
            0.012175184626086062,
            0.04262641777228591,
            -0.010140240479528273,
            -0.0007926006352274686,
            0.0008189156117211792,
            -0.00012427327939367087,
            -2.2852128960972873e-05,
            1.219751222603792e-05,
            -1.257491158221663e-06,
            -4.405378608554302e-07,
            1.6647975758577195e-07,
            -1.0134913651145502e-08,
            -7.38682484634985e-09,
            2.1543265323232786e-09,
            -3.755626085121612e-11,
            -1.1476697078463507e-10,
            2.6602453952805267e-11,
            8.542858106784996e-13,
            -1.6905935111661244e-12,
            3.135743652090955e-13,
            3.0119574153931334e-14,
            -2.3890724015526763e-14,
        ),
        (
            -2.4890297030571595,
            -0.7795046217873028,
            0.1783111980329788,
            -0.018244871046388684,
            -0.0011619664059336222,
            0.0007539620283849738,
            -0.00013958033633219554,
            1.4234099528303987e-05,
            -2.6844313286453246e-07,
            -2.2559075610038896e-07,
            5.744179047559763e-08,
            -9.015330842570936e-09,
            9.916989534463765e-10,
            -5.3947287643856505e-11,
            -7.618815319012089e-12,
            3.0142366368344992e-12,
            -5.948071374991705e-13,
            5.737536030536198e-14,
            -2.1826616182766363e-15,
            9.271202618898155e-15,
            -4.942192152455802e-16,
            5.8348268186115874e-15,
            -1.4690917154790963e-14,
            8.48423087879851e-15,
        ),
        (
            -3.218867505197757,
            -0.07972475825900342,
            0.024474083296842617,
            -0.004910894550097476,
            0.0006871080689581829,
            -6.577578004374597e-05,
            3.3346720553382973e-06,
            1.7047810189434913e-07,
            -6.271385030546099e-08,
            8.520795588676362e-09,
            -8.037932873248242e-10,
            5.6905084209741635e-11,
            -2.780860725789383e-12,
            4.2941759339722277e-14,
            4.6337800634345066e-14,
            -1.2324539340368762e-14,
            -1.78095190251478e-14,
            -9.591244443711375e-16,
            3.635319856392222e-14,
            -3.280783501514068e-15,
            -5.592848948753086e-15,
            -1.854314593651702e-15,
            -3.2212921991172508e-15,
            1.786951859448011e-14,
        ),
        (
            -3.2855985595818264,
            -0.005045536831633812,
            0.0016898585597251393,
            -0.00038451820173703743,
            6.488737830181886e-05,
            -8.505330905501604e-06,
            8.840173567551353e-07,
            -7.247097121765658e-08,
            4.431498379640347e-09,
            -1.5337055493628721e-10,
            -5.517296282154422e-12,
            1.5457276626932428e-12,
            -2.0345739924512106e-13,
            -9.133875950881618e-15,
            -7.296385556380987e-15,
            1.2603342085907466e-14,
            4.069230254405015e-14,
            -1.5398497563742632e-14,
            1.3786469474935556e-14,
            2.2399496297399104e-14,
            -1.337306471997881e-14,
            2.019345813226486e-14,
            1.868844216602417e-14,
            4.607685542214225e-15,
        ),
        (
            -3.2896556240359858,
            -0.00025777751953403715,
            9.006351248773185e-05,
            -2.1661600901648957e-05,
            3.924836191456138e-06,
            -5.645923039355724e-07,
            6.661857997534864e-08,
            -6.5780533313361665e-09,
            5.490614721028029e-10,
            -3.8682981198408716e-11,
            2.2703585621454303e-12,
            -1.178230292529144e-13,
            -2.7853448933734996e-14,
            8.82051699888463e-15,
            -2.3786477022502666e-14,
            4.7184172402522836e-15,
            2.0235800872219225e-14,
            -8.417247583630973e-15,
            -4.628332249995076e-15,
            -8.153841121444212e-15,
            -1.8058766973291226e-14,
            -3.8488465293949586e-14,
            -4.7068811296108725e-15,
            -2.904130997473918e-14,
        ),
        (
            -3.289858674574043,
            -1.1656222794505982e-05,
            4.1750895229779105e-06,
            -1.0360290084201323e-06,
            1.949439732151502e-07,
            -2.9352889244443937e-08,
            3.6625835939854e-09,
            -3.8788106793780566e-10,
            3.5448229316163096e-11,
            -2.8486537520717996e-12,
            2.0401459555945376e-13,
            -1.9997926455260518e-14,
            2.989605252371428e-14,
            -1.520740886315208e-14,
            6.386448096543091e-15,
            -2.0493784641537234e-14,
            -3.246037537210278e-16,
            1.3618509355870183e-15,
            1.9799656194231893e-14,
            4.439676797066258e-14,
            2.9713247733921504e-14,
            4.5136791276152946e-15,
            -5.315185401373638e-15,
            -2.0166521124166858e-15,
        ),
        (
            -3.289867742476786,
            -4.871774283780073e-07,
            1.7737553613543387e-07,
            -4.49046570983101e-08,
            8.649815195904603e-09,
            -1.3383797502344038e-09,
            1.7242220597606696e-10,
            -1.8929963234834486e-11,
            1.7764595320109464e-12,
            -2.0216000937635742e-13,
            -5.361844992205198e-14,
            1.7203558331543984e-14,
            -2.5544618621167457e-14,
            -5.89995119369892e-14,
            -4.046954183137549e-15,
            -5.865469219154658e-14,
            1.4115191281174062e-14,
            -2.8223015568286878e-14,
            -2.1856016929584905e-14,
            -3.141503421282163e-14,
            -7.829186049695523e-15,
            -6.781374518771331e-15,
            -2.4625720856296117e-14,
            2.0533559289156936e-16,
        ),
        (
            -3.2898681183338465,
            -1.9274445297786963e-08,
            7.09907852343196e-09,
            -1.8223752723089137e-09,
            3.5666890938270765e-10,
            -5.616520119072704e-11,
            7.369836251447975e-12,
            -7.668566906343119e-13,
            1.2401088088451923e-13,
            -1.0587900146309942e-14,
            7.255443165647454e-14,
            6.703819269789725e-15,
            -1.0457618207893812e-14,
            3.5608648382120344e-14,
            1.295797969809938e-14,
            2.1999028301838815e-14,
            3.4997363079339866e-14,
            4.8006803129804497e-14,
            6.344829172781501e-15,
            1.6452322703486428e-14,
            1.614352620621393e-14,
            -1.2127751620864734e-14,
            1.8928835705783685e-14,
            -1.5541469930561055e-14,
        ),
        (
            -3.2898681331159625,
            -7.323105593816882e-10,
            2.7212333641759794e-10,
            -7.048963966083415e-11,
            1.3960013050137261e-11,
            -2.2308484145867124e-12,
            3.1203699339407755e-13,
            -9.340012170143654e-15,
            -3.081100605209245e-14,
            -2.7842274795365075e-14,
            -8.371899029650873e-15,
            6.979543344524928e-15,
            -1.1497276706481746e-14,
            8.162108420670476e-15,
            -6.150764007286917e-14,
            -4.852648680946348e-14,
            -2.4635117956849906e-14,
            8.118909647971099e-16,
            2.269951012966553e-14,
            -1.8982205962825796e-14,
            7.289487332882665e-14,
            2.938750877569688e-14,
            -6.296951185975226e-14,
            -2.1708105769160175e-15,
        ),
        (
            -3.289868133675148,
            -2.6983320887717157e-11,
            1.0005941606554011e-11,
            -2.6498261242182554e-12,
            4.548804377466128e-13,
            -1.1199427969728158e-13,
            -1.4135757647375635e-14,
            7.731775580924545e-15,
            4.233552319578097e-14,
            4.9952131689503804e-14,
            3.482442938176277e-14,
            -2.0550815420359983e-15,
            -5.2088656788715335e-15,
            4.265330403416144e-14,
            -1.044868414724324e-14,
            6.637314268818028e-15,
            -4.265700382390572e-16,
            3.139340501391114e-14,
            8.204629354574646e-15,
            3.1969994257409973e-14,
            3.176808069653716e-14,
            2.0611800459463717e-14,
            -2.784330764709626e-14,
            -1.226725945414129e-14,
        ),
        (
            -3.2898681336957116,
            -1.0153637417985955e-12,
            3.854252548122545e-13,
            -5.3602502117248085e-14,
            6.158763640788798e-14,
            -4.495286951589937e-14,
            -1.3709073820802829e-14,
            2.905162329956542e-14,
            5.5590458680709545e-14,
            -2.244934719078883e-14,
            -9.792046579040244e-15,
            7.807544307117385e-14,
            3.2095969961479534e-14,
            1.2091141232286307e-14,
            1.6935456367649678e-14,
            5.1161559025958027e-14,
            5.929563038699854e-14,
            -3.412991788539305e-14,
            -5.4467372047186296e-14,
            -7.604807283401116e-14,
            -3.40970781302853e-14,
            4.210655269679665e-14,
            6.4303534702158554e-15,
            -2.5395335457440438e-14,
        ),
        (
            -3.2898681336964155,
            -1.9376342480152024e-14,
            5.260330615330447e-15,
            3.194184091132467e-14,
            -2.955620709621011e-14,
            5.2850078253793355e-14,
            -1.8507930952577354e-14,
            2.1244167397007595e-14,
            -2.0494147558579894e-15,
            3.3946732806824844e-14,
            -6.150286121114518e-14,
            -4.224500828896261e-14,
            1.015468971435687e-14,
            9.205570125261378e-16,
            -4.807424777755219e-14,
            -2.57811797217234e-15,
            -9.657932582281097e-15,
            -6.757351411473797e-14,
            1.4805493071592727e-14,
            3.1039117222556494e-14,
            -4.9759488546142855e-14,
            -6.267963040253486e-14,
            2.054649816348698e-14,
            -2.6390485110154482e-14,
        ),
    )
)


@_vec
def convection_G_definition(z0):
    """Convection coefficient G(z0) computed from the paper's definitions (paper-notes 4).

    G = −(1/μ) ∫ [v_x ∂_{z0}ρ + (v_z/∂x z0) ∂_zρ] dz for ρ of Eq. (front1), v_x of
    Eq. (vel1), v_z of Eq. (vz) (corrected, paper-notes 3). Limits: G ≈ 0.5021 z0 for
    z0 ≪ 1 (as Eq. Gz), G → −π²/3 for z0 ≫ 1 (sign opposite to Eq. Gz); zero at
    z0 ≈ 2.83. Odd in z0. Piecewise-Chebyshev table, accurate to ~1e-12.
    """
    a = abs(z0)
    if a >= 12 * _G_SEG_WIDTH:
        g = -_PI2 / 3.0
    else:
        j = int(a / _G_SEG_WIDTH)
        x = 2.0 * (a - j * _G_SEG_WIDTH) / _G_SEG_WIDTH - 1.0
        # Clenshaw recurrence for Σ c_k T_k(x)
        b1 = 0.0
        b2 = 0.0
        n = G_DEFINITION_TABLE.shape[1]
        for k in range(n - 1, 0, -1):
            b1, b2 = 2.0 * x * b1 - b2 + G_DEFINITION_TABLE[j, k], b1
        g = x * b1 - b2 + G_DEFINITION_TABLE[j, 0]
        if j == 0:
            g *= a
    return g if z0 >= 0.0 else -g


@_vec
def flux_f(z0):
    """Flux function f(z0) = z0 (z0² + 2π²), Eq. (ff): J = (μ/3) f(z0), Eq. (h2).

    Exact for the ansatz Eq. (front1), not only an interpolation (paper-notes).
    """
    return z0 * (z0 * z0 + 2.0 * _PI2)


@_vec
def flux_coefficient(mu, beta):
    """μβ/3: the flux of a fluidized layer is J = (μβ/3) f(z0), Eq. (h2), and the slope
    parameter of a deep layer obeys δ_t = (μβ/3) ∂x² f(z0), Eq. (delta)."""
    return mu * beta / 3.0


@_vec
def couette_delta(S, S0):
    """Couette slope parameter δ = S² − S0², Eq. (op-eq_couette1)."""
    return S * S - S0 * S0


@_vec
def couette_stress_rate(S, deficit, W, Gamma):
    """Boundary-stress law of Couette flow Ṡ = Γ(W − V(0)), Eq. (sigma3), with the plate
    velocity V(0) = S ∫(1−ρ)dz = S·`deficit`, Eq. (v1)."""
    return Gamma * (W - S * deficit)


@_vec
def mohr_coulomb_delta_3d(y, P, sigma_xy, phi0, phi1, L, g):
    """δ(y) between two vertical plates from the 3D Mohr–Coulomb condition, Eq. (mcc).

    δ(y) = [ (g²(y+L)² + σ_xy²) / (P² − g²(y+L)² − σ_xy²) − φ0² ] / (φ1² − φ0²),
    from φ = (σ1−σ3)/(2√(σ1σ3)) (Eq. mcc3) with σ_{1,3} = P ± √(g²(y+L)² + σ_xy²).
    Valid while P² > g²(y+L)² + σ_xy² (σ3 > 0); returns inf outside.
    """
    tau2 = g * g * (y + L) * (y + L) + sigma_xy * sigma_xy
    den = P * P - tau2
    if den <= 0.0:
        return math.inf
    return (tau2 / den - phi0 * phi0) / (phi1 * phi1 - phi0 * phi0)
