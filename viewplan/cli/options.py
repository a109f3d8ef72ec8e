"""The flags of the job options, derived from :class:`viewplan.spec.JobSpec` (name, type, default, help)."""

from __future__ import annotations

import argparse
import re
from dataclasses import fields

from ..spec import JobSpec

VISIBILITY_OPTIONS = ("cameras", "width", "height", "yfov_deg", "camera", "gsd_mm", "metres_per_unit", "up", "ground",
                      "min_altitude", "gimbal_pitch", "min_clearance", "visibility", "min_pixels", "max_range",
                      "max_incidence_deg", "min_resolution", "jobs")


AGENT_OPTIONS = ("episodes", "seed", "model", "protocol")


TOUR_OPTIONS = ("tour", "tour_start", "tour_closed", "tour_margin", "max_flight_length", "max_waypoints",
                "max_altitude")


SPEC_FIELDS = {f.name: f for f in fields(JobSpec)}



def flag(name: str) -> str:
    """The CLI flag of a spec field: ``min_pixels`` -> ``--min-pixels`` unless the field names its own."""
    return SPEC_FIELDS[name].metadata.get("flag") or "--" + name.replace("_", "-")



def add_spec_options(p: argparse.ArgumentParser, names, **defaults) -> None:
    """One flag per spec field, typed and defaulted from the spec (``defaults`` override a command's)."""
    for name in names:
        f = SPEC_FIELDS[name]
        default = defaults.get(name, f.default)
        unit = f" [{f.metadata['unit']}]" if f.metadata.get("unit") else ""
        helptext = f"{f.metadata['help']}{unit} (default: {default})"
        if f.type == "bool" and default is True:  # --tour-closed / --tour-open
            off = flag(name).removesuffix("-closed") + "-open"
            p.add_argument(flag(name), dest=name, action="store_true", default=True, help=helptext)
            p.add_argument(off, dest=name, action="store_false", help=f"the opposite of {flag(name)}")
            continue
        if f.type == "bool":
            p.add_argument(flag(name), dest=name, action="store_true", help=helptext)
            continue
        kind = (point if f.type.startswith("tuple") else int if f.type.startswith("int")
                else float if f.type.startswith("float") else str)
        p.add_argument(flag(name), dest=name, type=kind, default=default, help=helptext)



def point(text: str) -> tuple:
    """``x,y,z`` or ``min,max`` -> a tuple of floats (the spec checks how many)."""
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None



#: A value that argparse would take for a flag (it starts with '-'): numbers separated by commas.
_NUMBERS = re.compile(r"-[0-9.]+(,-?[0-9.]+)+")



def joined(argv: list[str]) -> list[str]:
    """``--gimbal-pitch -90,30`` as ``--gimbal-pitch=-90,30``: the value of a flag that takes several
    numbers would otherwise be read as a flag when it starts with a minus sign."""
    several = {flag(f.name) for f in fields(JobSpec) if str(f.type).startswith("tuple")}
    out = []
    for arg in argv:
        if out and out[-1] in several and _NUMBERS.fullmatch(arg):
            out[-1] += "=" + arg
        else:
            out.append(arg)
    return out
