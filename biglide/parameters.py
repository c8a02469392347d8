"""Physical parameters of the Biglide (Table IA of Allouche et al. 2017) -- the single source of every value.

All values are SI (m, kg, s, N). The table's millimetre-free values are used as printed, except
``J1``: the print reads "222.643e-4", an OCR artefact of "J_1 = 2.643e-4" (J2 = 2.539e-4 and the
ratio J1/J2 = 1.041 matches ms1/ms2 = 1.047; a uniform 0.07 m bar with ms = 0.0045 kg m has
J = 2.1e-4 kg m^2 about its end). See docs/model.md.

Quantities the paper does not give:

* ``b1``, ``b2`` -- viscous friction of the actuators (eq. 9 ``N11 = diag(b1, b2)`` and eq. 31),
  chosen 2.0 N s/m: at the bounding joint speed 0.428 m/s it dissipates 0.86 N, the same order as
  the Coulomb level ``Gamma_fc`` = 1 N, which is typical of lubricated linear guides.
* ``Gamma_max`` -- 50 N, the saturation the paper uses to bound lambda.
* ``delta_m`` -- payload, 0 kg by default (Table IA lists 0.816 kg as one of the studied cases).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

__all__ = [
    "Parameters",
    "ParameterSpec",
    "PARAMETER_SPECS",
    "NOMINAL",
    "MODEL_NAMES",
    "controller_model",
]


@dataclass(frozen=True)
class ParameterSpec:
    """Metadata of one parameter: unit, meaning, and the allowed range (``lower`` is exclusive when ``strict``).

    Parameters
    ----------
    name : str
        The parameter's name (a field of :class:`Parameters`).
    unit : str
        Its unit.
    description : str
        What it is.
    lower : float, optional
        Lower bound of the allowed range.
    strict : bool, optional
        True: value > lower; False: value >= lower.
    """

    name: str
    unit: str
    description: str
    lower: float = 0.0
    strict: bool = True  # True: value > lower; False: value >= lower


def _p(default: float, unit: str, description: str, *, lower: float = 0.0, strict: bool = True):
    return field(
        default=default,
        metadata={"unit": unit, "description": description, "lower": lower, "strict": strict},
    )


@dataclass(frozen=True, slots=True)
class Parameters:
    """Biglide parameters (Table IA, nominal model and augmented-plant additions).

    Nominal model (used by the controllers): ``a, m, m1, m2, ms1, ms2, J1, J2, g, b1, b2``.
    Augmented plant (Appendix 2): ``m_a, m_L1, m_L2, k_t, b_t, Gamma_fs, Gamma_fc, v_s, delta_m,
    Gamma_max``, with ``m_i = m_a + m_Li`` (checked).
    """

    a: float = _p(0.07, "m", "leg length")
    m: float = _p(0.034, "kg", "end-effector mass")
    m1: float = _p(0.804, "kg", "mass of slider 1 plus leg 1 (m_a + m_L1)")
    m2: float = _p(0.794, "kg", "mass of slider 2 plus leg 2 (m_a + m_L2)")
    ms1: float = _p(0.0045, "kg.m", "first moment of leg 1 about its slider joint", strict=False)
    ms2: float = _p(0.0043, "kg.m", "first moment of leg 2 about its slider joint", strict=False)
    J1: float = _p(2.643e-4, "kg.m2", "second moment of leg 1 about its slider joint", strict=False)
    J2: float = _p(2.539e-4, "kg.m2", "second moment of leg 2 about its slider joint", strict=False)
    g: float = _p(9.81, "m/s2", "gravity acceleration", strict=False)
    b1: float = _p(2.0, "N.s/m", "viscous friction of actuator 1 (not in the paper)", strict=False)
    b2: float = _p(2.0, "N.s/m", "viscous friction of actuator 2 (not in the paper)", strict=False)
    m_a: float = _p(0.7, "kg", "actuator (motor-side) mass of each slider")
    m_L1: float = _p(0.104, "kg", "link-side mass of slider 1")
    m_L2: float = _p(0.094, "kg", "link-side mass of slider 2")
    k_t: float = _p(3.88e3, "N/m", "transmission stiffness")
    b_t: float = _p(17.48, "N.s/m", "transmission damping", strict=False)
    Gamma_fs: float = _p(1.5, "N", "static (break-away) friction force", strict=False)
    Gamma_fc: float = _p(1.0, "N", "Coulomb friction force", strict=False)
    v_s: float = _p(0.1, "m/s", "Stribeck sliding-speed coefficient")
    delta_m: float = _p(0.0, "kg", "payload added to the end effector", strict=False)
    Gamma_max: float = _p(50.0, "N", "actuator force saturation")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"parameter {f.name}={value!r}: must be a real number")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"parameter {f.name}={value!r}: must be finite")
            lower, strict = f.metadata["lower"], f.metadata["strict"]
            if (strict and not value > lower) or (not strict and not value >= lower):
                rel = ">" if strict else ">="
                raise ValueError(
                    f"parameter {f.name}={value!r} {f.metadata['unit']}: allowed range is {rel} {lower:g}"
                )
        if self.Gamma_fc > self.Gamma_fs:
            raise ValueError(
                f"parameter Gamma_fc={self.Gamma_fc!r} N: allowed range is 0 <= Gamma_fc <= "
                f"Gamma_fs={self.Gamma_fs!r} N (Coulomb level cannot exceed the break-away level)"
            )
        for i, (mi, mLi) in enumerate(((self.m1, self.m_L1), (self.m2, self.m_L2)), start=1):
            if abs(mi - (self.m_a + mLi)) > 1e-9 * max(1.0, mi):
                raise ValueError(
                    f"parameter m{i}={mi!r} kg: must equal m_a + m_L{i} = {self.m_a!r} + {mLi!r} = "
                    f"{self.m_a + mLi!r} kg (Appendix 2: m_i = m_a + m_Li); set them consistently"
                )
        # A leg's centre of mass must lie within reach of physical bars: J_i >= ms_i^2 / m_leg is
        # not checkable without the leg mass, but J_i >= 0 and ms_i >= 0 are.

    # -- derived quantities -------------------------------------------------------------------
    @property
    def eta1(self) -> float:
        """eta_1 = ms_1 / a [kg] (eq. 20; the only reading of the OCR'd definition that makes the
        print's M(X) and G(X) right)."""
        return self.ms1 / self.a

    @property
    def eta2(self) -> float:
        """eta_2 = ms_2 / a [kg] (eq. 20)."""
        return self.ms2 / self.a

    @property
    def total_mass(self) -> float:
        """Global mass of the robot m + m1 + m2 [kg] (1.632 kg; the paper's 100 % payload)."""
        return self.m + self.m1 + self.m2

    def with_(self, **changes: float) -> Parameters:
        """A copy with some values changed (validated).

        Parameters
        ----------
        **changes : float
            New values by parameter name (SI units, those of :data:`PARAMETER_SPECS`).

        Returns
        -------
        Parameters

        Raises
        ------
        ValueError
            An unknown name, or a value outside its allowed range.
        """
        unknown = sorted(set(changes) - set(PARAMETER_NAMES))
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}; known: {', '.join(PARAMETER_NAMES)}")
        return replace(self, **changes)

    def nominal(self) -> Parameters:
        """The controllers' model: the same robot with no payload knowledge (delta_m = 0).

        Returns
        -------
        Parameters
        """
        return replace(self, delta_m=0.0)

    def as_dict(self) -> dict[str, float]:
        """The parameters by field name, as floats (SI units).

        Returns
        -------
        dict of str to float
        """
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


PARAMETER_SPECS: tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(
        f.name,
        f.metadata["unit"],
        f.metadata["description"],
        f.metadata["lower"],
        f.metadata["strict"],
    )
    for f in fields(Parameters)
)
PARAMETER_NAMES: tuple[str, ...] = tuple(s.name for s in PARAMETER_SPECS)
NOMINAL = Parameters()

MODEL_NAMES: tuple[str, ...] = ("a", "m", "m1", "m2", "ms1", "ms2", "J1", "J2", "g", "b1", "b2")
"""the nominal model's parameters: what a controller knows of the robot (its FMU's
parameters of the same names)"""


def controller_model(values: dict[str, float], base: Parameters | None = None) -> Parameters:
    """A controller's model of the robot: ``base`` (default the nominal model, no payload) with
    ``values`` of :data:`MODEL_NAMES` [SI units], the slider masses split as in Table IA: the
    actuator mass ``m_a`` stays and the link-side masses follow, ``m_Li = m_i - m_a`` (the
    model has no ``m_a``, ``m_Li`` of its own, so a controller's ``m1`` differing from the
    plant's is a model mismatch, not an inconsistent robot). The controller FMUs build their
    model by the same rule.

    Parameters
    ----------
    values : dict of str to float
        Some of :data:`MODEL_NAMES` and their values.
    base : Parameters, optional
        The model they change (default ``NOMINAL.nominal()``).

    Raises
    ------
    ValueError
        A value out of its range, or a slider mass not above ``m_a`` [kg].

    Returns
    -------
    Parameters
    """
    base = NOMINAL.nominal() if base is None else base
    changes = dict(values)
    for i in (1, 2):
        if f"m{i}" in changes and f"m_L{i}" not in changes:
            changes[f"m_L{i}"] = changes[f"m{i}"] - changes.get("m_a", base.m_a)
    return base.with_(**changes)
