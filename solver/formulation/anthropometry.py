"""Subject scaling: the arm's segment parameters from body mass, stature and sex.

The table is de Leva's (1996) adjustment of Zatsiorsky and Seluyanov's segment inertia
parameters (gamma-ray scanning of 100 male and 15 female subjects), its Table 4: each
segment's mass as a fraction of body mass, its centre of mass as a fraction of its length
from the proximal joint centre, and its radii of gyration about the sagittal, transverse
and longitudinal axes through the centre of mass, as fractions of its length. Segment
lengths come from the mean lengths of de Leva's sample scaled by stature (the upper arm
from the shoulder to the elbow joint centre, the forearm from the elbow to the wrist joint
centre, the hand from the wrist joint centre to the third metacarpale).

The arm's second link is the forearm and the hand as one rigid body (no wrist joint; the
hand along the forearm's axis, as for the paper's Tables 2 and 6): its mass is the sum, its
centre of mass the weighted mean, its moments of inertia by the parallel-axis theorem.
The models' equal transverse moments (``I1x = I1y``, eq. 87; the planar arm's ``I`` about
the axis normal to its plane) are the mean of de Leva's sagittal and transverse moments.

Segment lengths given in the model spec (measured, e.g. from markers) take precedence over
the table's: the centres of mass and radii of gyration then scale with the measured lengths.
Every other parameter given in the spec is kept too; :func:`scaled_parameters` says where
each one came from.

References
----------
de Leva P (1996) Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters. Journal
of Biomechanics 29:1223-1230.
Zatsiorsky V, Seluyanov V (1983) The mass and inertia characteristics of the main segments
of the human body. In: Matsui H, Kobayashi K (eds) Biomechanics VIII-B. Human Kinetics,
Champaign, pp 1152-1159.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from solver.contract.spec import AnthropometrySpec, Arm4Spec, Planar2Spec
from solver.formulation.models.base import unit_of

__all__ = [
    "SegmentFractions",
    "DE_LEVA_1996",
    "SOURCE",
    "Link",
    "arm_links",
    "scaled",
    "scaled_parameters",
]

#: How the result names the table.
SOURCE = "de Leva (1996), Table 4"


@dataclass(frozen=True)
class SegmentFractions:
    """One segment of de Leva's Table 4 for one sex.

    Attributes
    ----------
    length : float
        Mean segment length of the sample over its mean stature.
    mass : float
        Segment mass over body mass.
    com : float
        Distance of the centre of mass from the proximal joint centre over the length.
    r_sagittal, r_transverse, r_longitudinal : float
        Radii of gyration about the axes through the centre of mass, over the length.
    """

    length: float
    mass: float
    com: float
    r_sagittal: float
    r_transverse: float
    r_longitudinal: float


def _segment(length_mm: float, stature_mm: float, *fractions: float) -> SegmentFractions:
    mass, com, r_s, r_t, r_l = (f / 100 for f in fractions)
    return SegmentFractions(length_mm / stature_mm, mass, com, r_s, r_t, r_l)


#: de Leva (1996) Table 4 by sex and segment: mean length (mm) over mean stature (1741 mm
#: male, 1735 mm female), then mass (% body mass), centre of mass (% length) and radii of
#: gyration sagittal, transverse, longitudinal (% length).
DE_LEVA_1996: dict[str, dict[str, SegmentFractions]] = {
    "male": {
        "upper_arm": _segment(281.7, 1741, 2.71, 57.72, 28.5, 26.9, 15.8),
        "forearm": _segment(268.9, 1741, 1.62, 45.74, 27.6, 26.5, 12.1),
        "hand": _segment(86.2, 1741, 0.61, 79.00, 62.8, 51.3, 40.1),
    },
    "female": {
        "upper_arm": _segment(275.1, 1735, 2.55, 57.54, 27.8, 26.0, 14.8),
        "forearm": _segment(264.3, 1735, 1.38, 45.59, 26.1, 25.7, 9.4),
        "hand": _segment(78.0, 1735, 0.56, 74.74, 53.1, 45.4, 33.5),
    },
}


@dataclass(frozen=True)
class Link:
    """Inertial parameters of one link of the arm.

    Attributes
    ----------
    length : float
        Joint to joint (or to the end of the link), m.
    mass : float
        kg.
    com : float
        Proximal joint to centre of mass, m.
    transverse : float
        Moment of inertia about a transverse axis through the centre of mass, kg m^2.
    longitudinal : float
        Moment of inertia about the long axis, kg m^2.
    """

    length: float
    mass: float
    com: float
    transverse: float
    longitudinal: float


def _link(seg: SegmentFractions, body_mass: float, length: float) -> Link:
    mass = seg.mass * body_mass
    return Link(
        length=length,
        mass=mass,
        com=seg.com * length,
        transverse=mass * length**2 * (seg.r_sagittal**2 + seg.r_transverse**2) / 2,
        longitudinal=mass * (seg.r_longitudinal * length) ** 2,
    )


def arm_links(
    subject: AnthropometrySpec, l1: float | None = None, l2: float | None = None
) -> tuple[Link, Link]:
    """The upper arm and the forearm-with-hand of a subject (module notes).

    Parameters
    ----------
    subject : AnthropometrySpec
        Body mass (kg), stature (m), sex.
    l1, l2 : float, optional
        Measured upper-arm and forearm lengths (m); the table's (scaled by stature) when
        omitted. The hand's length is always the table's.

    Returns
    -------
    (Link, Link)
        The second link's ``length`` is the forearm's (elbow to wrist: the end of the arm
        in the models); its mass, centre of mass and moments include the hand.
    """
    table = DE_LEVA_1996[subject.sex]
    upper_seg, fore_seg, hand_seg = table["upper_arm"], table["forearm"], table["hand"]
    upper = _link(upper_seg, subject.mass, upper_seg.length * subject.height if l1 is None else l1)
    fore = _link(fore_seg, subject.mass, fore_seg.length * subject.height if l2 is None else l2)
    hand = _link(hand_seg, subject.mass, hand_seg.length * subject.height)
    mass = fore.mass + hand.mass
    hand_com = fore.length + hand.com
    com = (fore.mass * fore.com + hand.mass * hand_com) / mass
    transverse = (
        fore.transverse
        + fore.mass * (com - fore.com) ** 2
        + hand.transverse
        + hand.mass * (hand_com - com) ** 2
    )
    return upper, Link(fore.length, mass, com, transverse, fore.longitudinal + hand.longitudinal)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def _table_values(spec: Planar2Spec | Arm4Spec, given: set[str]) -> dict[str, float]:
    """The table's value of each parameter of ``spec``; the lengths in ``given`` are kept
    (measured) and the others the table's."""
    assert spec.anthropometry is not None
    upper, fore = arm_links(
        spec.anthropometry,
        spec.l1 if "l1" in given else None,
        spec.l2 if "l2" in given else None,
    )
    values = {
        "l1": upper.length,
        "l2": fore.length,
        "m1": upper.mass,
        "m2": fore.mass,
        "r1": upper.com,
        "r2": fore.com,
    }
    if isinstance(spec, Arm4Spec):
        values |= {
            "I1x": upper.transverse,
            "I1z": upper.longitudinal,
            "I2x": fore.transverse,
            "I2z": fore.longitudinal,
        }
    else:
        values |= {"I1": upper.transverse, "I2": fore.transverse}
    return values


def scaled(spec: Any) -> Any:
    """A model spec with its ``anthropometry`` applied (other specs unchanged).

    Parameters
    ----------
    spec : model spec
        ``planar2`` or ``arm4`` with an ``anthropometry`` block: every parameter the spec
        does not give is the table's (module notes); given ones are kept.

    Returns
    -------
    model spec
        Of the same type, every parameter explicit, the ``anthropometry`` block kept (so
        scaling it again changes nothing).
    """
    if not isinstance(spec, Planar2Spec | Arm4Spec) or spec.anthropometry is None:
        return spec
    given = set(spec.model_fields_set)
    update = {k: v for k, v in _table_values(spec, given).items() if k not in given}
    return type(spec).model_validate({**spec.model_dump(), **update})


def scaled_parameters(spec: Any) -> list[dict[str, Any]]:
    """Every length and inertial parameter of a model, its value and where it came from.

    Parameters
    ----------
    spec : Planar2Spec or Arm4Spec
        As written, or as :func:`scaled` (and a stored, validated spec) has it: the sources
        are read from the values, so both say the same.

    Returns
    -------
    list of dict
        ``{"name", "value", "unit", "source"}`` per parameter, ``source`` one of
        :data:`SOURCE` with the subject (the table's value, with the lengths that were
        measured), ``"given"`` (a value of the spec, e.g. a length measured from markers)
        or ``"default"`` (the model's default: the paper's table).
    """
    full = scaled(spec)
    fields = type(full).model_fields
    table: dict[str, float] = {}
    measured: set[str] = set()
    source = ""
    if full.anthropometry is not None:
        subject = full.anthropometry
        lengths = _table_values(full, set())
        measured = {k for k in ("l1", "l2") if not _close(getattr(full, k), lengths[k])}
        table = _table_values(full, measured)
        source = f"{SOURCE}: {subject.sex}, {subject.mass:g} kg, {subject.height:g} m" + (
            f", measured {' and '.join(sorted(measured))}" if measured else ""
        )
    out = []
    for name, field in fields.items():
        if name in ("type", "anthropometry"):
            continue
        value = float(getattr(full, name))
        if name in table and name not in measured and _close(value, table[name]):
            origin = source
        elif not table and value == field.default:
            origin = "default"
        else:
            origin = "given"
        out.append(
            {"name": name, "value": value, "unit": unit_of(field.description), "source": origin}
        )
    return out
